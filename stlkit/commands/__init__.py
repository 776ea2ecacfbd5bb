"""One module per `stlkit` subcommand (see `stlkit.cli`)."""
