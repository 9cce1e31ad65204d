"""The `hldesign` command line: one module per command (docs/cli.md)."""
