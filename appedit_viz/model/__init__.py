"""Application state without Qt: the document, its events, commands and sessions.

Views subscribe to the document's signals; they never talk to each other.
"""
