"""One module per subcommand, each with `run(cfg) -> dict` and `validate(cfg)`."""
