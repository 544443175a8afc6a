"""The pipeline's stages, in one place (docs/design.md section 2)."""
