"""One module per ``trav`` verb (see ``scenarios/cli.py`` for the contract)."""
