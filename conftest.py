"""Docstring examples run as a reader copies them: in a fresh namespace, not their module's.

An example that uses a name it does not import fails here, as it would in a user's session.
"""


def pytest_collection_modifyitems(items):
    for item in items:
        example = getattr(item, "dtest", None)  # pytest's doctest items
        if example is not None:
            example.globs = {"__name__": "__main__"}
