"""The command line's own error: `UsageError`, a value that names nothing usable
(a scene that is no file, folder or built-in name; an option the scene cannot take).
Every verb raises this one class and `reports.cli` ends it with one line on stderr
and exit status 2. A bad scene is `scenes.SceneError`, not this.
"""


class UsageError(Exception):
    """A bad command-line value that argparse cannot catch by itself: exit status 2, one line."""


__all__ = ["UsageError"]
