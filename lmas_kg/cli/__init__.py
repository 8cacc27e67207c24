"""The `lmas` command, an entry point like the FastAPI app: one module per subcommand group,
each parsing its arguments and printing, the work itself done by `lmas_kg.service`."""
