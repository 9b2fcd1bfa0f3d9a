"""The commands: each `zoo` subcommand's main, which parses nothing (zoo/cli.py does), calls the library and prints."""
