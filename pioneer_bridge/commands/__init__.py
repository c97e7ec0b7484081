"""One module per `pioneer-bridge` verb (see pioneer_bridge/cli.py)."""
