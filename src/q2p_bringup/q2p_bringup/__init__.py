"""The q2p launcher: starts the node graph from config/*.yaml, records an MCAP bag, writes the report."""
