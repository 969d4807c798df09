"""Errors that commands report as one clear line with exit code 2."""


class InputError(ValueError):
    """
    Bad user input: a file, field, argument or value that cannot be used.

    The message always names where the problem is (file and field, or the
    command-line option) and what is wrong, so that commands can print it as
    one line without a traceback.
    """


class ScenarioError(InputError):
    """
    A scenario file that cannot be loaded.

    Examples
    --------
    >>> str(ScenarioError('a.yaml', 'observer.max_speed', 'must be >= 0, got -1'))
    'a.yaml: observer.max_speed: must be >= 0, got -1'

    """

    def __init__(self, path: str, field: str, problem: str) -> None:
        self.path = path
        self.field = field
        self.problem = problem
        where = f'{path}: {field}' if field else str(path)
        super().__init__(f'{where}: {problem}')
