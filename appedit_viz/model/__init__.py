"""Application state without Qt: the document, its events, commands and sessions,
and the painting scheduler that decides when to build the graph and when to solve.

Views subscribe to the document's signals; they never talk to each other.
"""
