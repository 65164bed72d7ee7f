"""The checks file: which characteristic function screens which telemetry columns.

A checks file is TOML with a list of ``[[check]]`` tables::

    [[check]]
    name = "attitude"                 # the flag column's name in flags.csv
    function = "quaternion_norm"      # one of FUNCTION_ARGUMENTS, or "expression"
    arguments = ["q0", "q1", "q2", "q3"]
    tolerance = 1e-3                  # optional: Δ of the window; estimated when absent
    n_sigma = 5.0                     # optional: Δ = n_sigma · robust σ when estimated
    restore = true                    # optional: restore the corrupted values

    [[check]]
    name = "rate"
    function = "expression"
    expression = "sqrt(wx**2 + wy**2 + wz**2)"
    arguments = ["wx", "wy", "wz"]
    filter = "slow"                   # a preset of the rule for non-constant functions

This module only reads and checks the file; :mod:`boresight.telemetry.screen` runs it.
"""

import ast
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from boresight.errors import InputError

FUNCTION_ARGUMENTS = {
    "sum_of_squares": "two or more same-unit components x1, x2, …",
    "unit_vector_sum": "three components per vector: r1x, r1y, r1z, r2x, r2y, r2z, …",
    "quaternion_norm": "the four components (any order: the norm does not depend on it)",
    "quaternion_continuity": "the four components, in one order throughout",
    "sin_cos": "sin α, cos α",
    "dcm_rows": "the nine elements row by row: m11, m12, m13, m21, …, m33",
    "dcm_columns": "the nine elements row by row: m11, m12, m13, m21, …, m33",
    "dcm_total": "the nine elements row by row: m11, m12, m13, m21, …, m33",
    "dcm_cofactor": "the nine elements row by row: m11, m12, m13, m21, …, m33",
    "gravity_meridian": "r_x, r_y, r_z, g_x, g_y, g_z (the radius vector, then gravity)",
    "thrust_axis": "a1, a2, a3 (apparent acceleration), m11, m12, m13 (the DCM's first row)",
    "expression": "the names the expression uses",
}
"""Each function the checks file may name, and the arguments it takes, in order."""

COUNTS = {"quaternion_norm": 4, "quaternion_continuity": 4, "sin_cos": 2, "dcm_rows": 9,
          "dcm_columns": 9, "dcm_total": 9, "dcm_cofactor": 9, "gravity_meridian": 6,
          "thrust_axis": 6}

FILTERS = ("window", "local", "hampel", "difference", "smooth", "slow", "fast", "signal")

_KEYS = {"name", "function", "arguments", "tolerance", "expected", "n_sigma", "filter",
         "window", "restore", "expression", "transform"}

_EXPRESSION_FUNCTIONS = {"sqrt": np.sqrt, "abs": np.abs, "sin": np.sin, "cos": np.cos,
                         "tan": np.tan, "arcsin": np.arcsin, "arccos": np.arccos,
                         "arctan": np.arctan, "arctan2": np.arctan2, "hypot": np.hypot,
                         "exp": np.exp, "log": np.log, "log10": np.log10}


@dataclass(frozen=True)
class Check:
    """One characteristic function over named columns, and the rule that screens it.

    Attributes
    ----------
    name : str
    function : str
        A key of :data:`FUNCTION_ARGUMENTS`.
    arguments : tuple of str
        Column names, in the order the function documents.
    tolerance : float, optional
        Δ of the window; estimated from the data's own noise when None.
    expected : float, optional
        The function's known value; the function's own (1 for a quaternion norm, 3
        for (2), …) when None.
    n_sigma : float
        The estimated Δ in robust sigmas (and the filters' threshold).
    filter : str, optional
        For functions that are not constant: "hampel", "difference", "smooth" (a
        function smooth over five samples that moves more than its noise between
        them, such as (1) on an orbit: :func:`~boresight.telemetry.smooth.smooth_filter`),
        or a preset "slow", "fast", "signal"; "window" forces the tolerance window.
        A filter screens the magnitude of a function of several components, except
        "smooth", which screens each component (also for a constant function such
        as (4), whose value then only has to be smooth: a thrust direction that
        wanders).  For a
        constant function whose noise comes in bursts (thrust under vibration):
        "local", the window about the constant with a half-width of ``n_sigma``
        local robust σ (:func:`~boresight.telemetry.rules.local_window`).
    window : int, optional
        Samples in the running window of the Hampel filter, or of the local scale
        of ``filter = "local"`` (31 by default) or ``"smooth"`` (501).
    restore : bool
        Restore the corrupted values (by the function's own properties where it has
        them, else by interpolation).
    expression : str, optional
        For ``function = "expression"``: arithmetic over the argument names.
    transform : numpy.ndarray, optional
        For ``gravity_meridian``: the 3×3 matrix from the measurement frame to the
        geocentric inertial frame.
    """

    name: str
    function: str
    arguments: tuple[str, ...]
    tolerance: float | None = None
    expected: float | None = None
    n_sigma: float = 5.0
    filter: str | None = None
    window: int | None = None
    restore: bool = False
    expression: str | None = None
    transform: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self):
        fields = _checked_fields(f"Check {self.name!r}", self.name, self.function,
                                 self.arguments, self.tolerance, self.expected, self.n_sigma,
                                 self.filter, self.window, self.restore, self.expression,
                                 self.transform)
        for key, value in fields.items():
            object.__setattr__(self, key, value)


def read_checks(path) -> list[Check]:
    """Read and check a checks file (TOML, a list of ``[[check]]`` tables)."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(f"{path}: cannot read the checks file ({error.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise InputError(f"{path}: not a TOML checks file ({error})") from None
    tables = document.get("check")
    if not isinstance(tables, list) or not tables:
        raise InputError(f"{path}: a checks file needs at least one [[check]] table with "
                         "name, function and arguments")
    checks = [parse_check(table, f"{path}: check {k + 1}") for k, table in enumerate(tables)]
    names = [c.name for c in checks]
    if len(set(names)) != len(names):
        raise InputError(f"{path}: check names must be unique (got {names})")
    return checks


def parse_check(table: dict, where: str = "check") -> Check:
    """A :class:`Check` from one ``[[check]]`` table, every field checked."""
    if not isinstance(table, dict):
        raise InputError(f"{where}: must be a table with name, function and arguments")
    unknown = set(table) - _KEYS
    if unknown:
        raise InputError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(_KEYS)}")
    for key in ("name", "function", "arguments"):
        if key not in table:
            raise InputError(f"{where}: missing '{key}'")
    arguments = table["arguments"]
    if not isinstance(arguments, list):
        raise InputError(f"{where} ({table['name']}): arguments must be a list of column "
                         "names")
    fields = _checked_fields(where, table["name"], table["function"], tuple(arguments),
                             table.get("tolerance"), table.get("expected"),
                             table.get("n_sigma"), table.get("filter"), table.get("window"),
                             table.get("restore", False), table.get("expression"),
                             table.get("transform"))
    return Check(**fields)


def _checked_fields(where, name, function, arguments, tolerance, expected, n_sigma, filter_,
                    window, restore, expression, transform) -> dict:
    """A :class:`Check`'s fields, each checked (the message starts with ``where``) and
    made its type: what :func:`parse_check` reads from a file and what ``Check(...)``
    is given in Python are held to the same rules."""
    if not (isinstance(name, str) and name.strip(". ") and name != "rejected"
            and not set(name) & set(',/\\\0')):
        raise InputError(f"{where}: name {name!r} must be a non-empty string without commas "
                         "or slashes (it names a column of flags.csv and the file of its "
                         "plot), other than 'rejected'")
    if function not in FUNCTION_ARGUMENTS:
        raise InputError(f"{where} ({name}): function {function!r} is not one of "
                         f"{sorted(FUNCTION_ARGUMENTS)}")
    if not (isinstance(arguments, tuple | list) and arguments
            and all(isinstance(a, str) and a for a in arguments)):
        raise InputError(f"{where} ({name}): arguments must be a list of column names")
    _check_count(function, arguments, f"{where} ({name})")
    if function == "expression":
        if not isinstance(expression, str):
            raise InputError(f"{where} ({name}): function 'expression' needs "
                             "expression = \"...\" over the argument names")
        compile_expression(expression, arguments)
    elif expression is not None:
        raise InputError(f"{where} ({name}): 'expression' is only for function = 'expression'")
    tolerance = _positive(tolerance, "tolerance", where, name)
    n_sigma = _positive(n_sigma, "n_sigma", where, name)
    if expected is not None and not (isinstance(expected, int | float | np.number)
                                     and np.isfinite(expected)):
        raise InputError(f"{where} ({name}): expected must be a number")
    if filter_ is not None and filter_ not in FILTERS:
        raise InputError(f"{where} ({name}): filter {filter_!r} is not one of {FILTERS}")
    if window is not None and not (isinstance(window, int | np.integer) and window >= 3
                                   and window % 2):
        raise InputError(f"{where} ({name}): window must be an odd number of samples ≥ 3")
    if not isinstance(restore, bool | np.bool_):
        raise InputError(f"{where} ({name}): restore must be true or false")
    if transform is not None:
        if function != "gravity_meridian":
            raise InputError(f"{where} ({name}): 'transform' is only for gravity_meridian")
        try:
            transform = np.array(transform, dtype=np.float64)
        except (TypeError, ValueError):
            transform = None
        if transform is None or transform.shape != (3, 3) or not np.all(np.isfinite(transform)):
            raise InputError(f"{where} ({name}): transform must be a 3×3 matrix of numbers, "
                             "[[a, b, c], [d, e, f], [g, h, i]]")
    return dict(name=name, function=function, arguments=tuple(arguments),
                tolerance=tolerance, expected=None if expected is None else float(expected),
                n_sigma=5.0 if n_sigma is None else n_sigma, filter=filter_,
                window=None if window is None else int(window), restore=bool(restore),
                expression=expression, transform=transform)


def compile_expression(expression: str, names):
    """A function of the named columns from arithmetic text, without ``eval``.

    Only numbers, the argument names, + − * / ** and the functions of
    ``_EXPRESSION_FUNCTIONS`` (numpy's) are allowed.

    Examples
    --------
    >>> f = compile_expression("sqrt(a**2 + b**2)", ["a", "b"])
    >>> float(f({"a": np.array([3.0]), "b": np.array([4.0])})[0])
    5.0
    """
    try:
        tree = ast.parse(expression, mode="eval")
    except SyntaxError as error:
        raise InputError(f"expression {expression!r} is not valid: {error.msg}") from None
    allowed = set(names)
    operators = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
                 ast.Div: np.divide, ast.Pow: np.power}

    def build(node):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            value = float(node.value)
            return lambda columns: value
        if isinstance(node, ast.Name):
            if node.id not in allowed:
                raise InputError(f"expression {expression!r}: {node.id!r} is not among the "
                                 f"arguments {sorted(allowed)}")
            return lambda columns: columns[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in operators:
            op, left, right = operators[type(node.op)], build(node.left), build(node.right)
            return lambda columns: op(left(columns), right(columns))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            inner = build(node.operand)
            sign = -1.0 if isinstance(node.op, ast.USub) else 1.0
            return lambda columns: sign * inner(columns)
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _EXPRESSION_FUNCTIONS and not node.keywords):
            function, args = _EXPRESSION_FUNCTIONS[node.func.id], [build(a) for a in node.args]
            return lambda columns: function(*(a(columns) for a in args))
        raise InputError(f"expression {expression!r}: only numbers, the argument names, "
                         f"+ - * / ** and {sorted(_EXPRESSION_FUNCTIONS)} are allowed")

    return build(tree)


def _check_count(function, arguments, where):
    count = len(arguments)
    need = COUNTS.get(function)
    if need is not None and count != need:
        raise InputError(f"{where}: {function} takes {need} arguments "
                         f"({FUNCTION_ARGUMENTS[function]}), got {count}")
    if function == "sum_of_squares" and count < 2:
        raise InputError(f"{where}: sum_of_squares takes two or more components")
    if function == "unit_vector_sum" and (count < 3 or count % 3):
        raise InputError(f"{where}: unit_vector_sum takes three components per vector, "
                         f"got {count}")
    if len(set(arguments)) != count:
        raise InputError(f"{where}: an argument is named twice: {list(arguments)}")


def _positive(value, key, where, name):
    if value is None:
        return None
    if not (isinstance(value, int | float | np.number) and not isinstance(value, bool)
            and np.isfinite(value) and value > 0):
        raise InputError(f"{where} ({name}): {key} must be a positive number, got {value!r}")
    return float(value)
