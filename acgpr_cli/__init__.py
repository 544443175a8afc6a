"""The acgpr command line: thin Typer commands that parse options and call pipelines."""
