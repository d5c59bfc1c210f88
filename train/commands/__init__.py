"""One module per ``coop-push`` subcommand (``add_arguments(parser)``, ``run(args) -> int``), each thin:
it parses, calls the layer that does the job and prints."""
