/* The multi-level Otsu search of pipelines/roi/otsu.py as a compiled loop.
 *
 * W[k], M[k] (k = 0..nb): mass and centred first moment of bins 0..k-1 (cumulative sums
 * with a leading 0). F[k][b]: best between-class score of bins 0..b cut into k + 1
 * contiguous classes; arg[k][b]: the first bin of the last class at that optimum (the first
 * maximiser in ascending order, as numpy.argmax picks it). Only F[classes-1][nb-1] is needed
 * of the last row. Writes the last bin of each class but the last into splits (classes - 1).
 * Same operations, in the same order, as the NumPy programme: the results are identical.
 */
#include <math.h>

static double class_score(const double *W, const double *M, int a, int b)
{
    double w = W[b + 1] - W[a];
    double m = M[b + 1] - M[a];
    return w > 0.0 ? m * m / w : 0.0;
}

void acgpr_otsu_splits(int nb, int classes, const double *W, const double *M,
                       double *F, int *arg, int *splits)
{
    for (int b = 0; b < nb; ++b)
        F[b] = W[b + 1] > 0.0 ? M[b + 1] * M[b + 1] / W[b + 1] : 0.0;
    for (int k = 1; k < classes; ++k) {
        const double *prev = F + (long)(k - 1) * nb;
        double *cur = F + (long)k * nb;
        int *ak = arg + (long)k * nb;
        for (int b = 0; b < nb; ++b) {
            cur[b] = -INFINITY;
            ak[b] = 0;
        }
        int b0 = (k == classes - 1) ? nb - 1 : k;
        for (int b = b0; b < nb; ++b) {
            double best = -INFINITY;
            int best_a = 0;
            for (int a = k; a <= b; ++a) {
                double s = prev[a - 1] + class_score(W, M, a, b);
                if (s > best) {
                    best = s;
                    best_a = a;
                }
            }
            cur[b] = best;
            ak[b] = best_a;
        }
    }
    int b = nb - 1;
    for (int k = classes - 1; k >= 1; --k) {
        int a = arg[(long)k * nb + b];
        splits[k - 1] = a - 1;
        b = a - 1;
    }
}
