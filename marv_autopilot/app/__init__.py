"""The application layer: wires the pure core to its edges for ``marv`` subcommands."""
