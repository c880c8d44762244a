"""The language of `expect.checks`: small, safe, typed expressions over the run summary.

    poses.gyrodometry.error < 0.5 * poses.encoders.error
    stack.height == min(len(crates), stack.capacity) and coverage.fraction >= 0.95

Allowed: the summary's field names (behaviors/summary_schema.py), numbers, text in quotes,
True/False/None, `+ - * / // % **`, comparisons (`< <= > >= == !=`, chained), `and`/`or`
(short-circuit) and `not`, `.field` and `[key]` / `[index]` on summary values, and the calls
abs, min, max, len, sqrt. Nothing else: no other name, no attribute or key that starts with `_`,
no lambda, comprehension, slice or keyword. A check is a condition (its value true or false).

Bounded: a check has at most `MAX_CHARS` characters and `MAX_NODES` parts (no loops, so that
bounds its steps); a number may not exceed `MAX_NUMBER` in size (so `**` is refused before it
is computed when its result would), text and lists built by `+`/`*` at most `MAX_LENGTH` long.

`compile_check` parses and type-checks a check against the schema (at `botlab validate`):
a `CheckError` carries the message and its column in the check. Parts made of constants only
are computed then, so `10.0**400` is refused before the run. `evaluate_check` computes a
compiled check on a summary (plain JSON data) and returns (value, operands): the operands of
the comparisons it evaluated, for the failure message (`final_pose_error = 0.071`).
"""

from __future__ import annotations

import ast
import difflib
import math
import operator
import warnings
from dataclasses import dataclass

from .summary_schema import ANY, SUMMARY, Type

MAX_CHARS = 500          # characters of a check
MAX_NODES = 200          # parts of its syntax tree
MAX_DEPTH = 40           # nesting of those parts
MAX_NUMBER = 1e308       # the largest magnitude of a number computed (a float's range)
MAX_LENGTH = 10_000      # characters of text, items of a list computed by + or *

FUNCTIONS = ("abs", "min", "max", "len", "sqrt")
_ORDER = {ast.Lt: ("<", operator.lt), ast.LtE: ("<=", operator.le), ast.Gt: (">", operator.gt),
          ast.GtE: (">=", operator.ge)}
_EQUAL = {ast.Eq: ("==", operator.eq), ast.NotEq: ("!=", operator.ne)}
_ARITH = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//", ast.Mod: "%", ast.Pow: "**"}
_NUM, _INT, _BOOL, _STR, _NULL = Type("num"), Type("int"), Type("bool"), Type("str"), Type("null")


class CheckError(Exception):
    """What is wrong with a check, and where: `col`, 0-based, in the check's text."""

    def __init__(self, message: str, col: int = 0):
        super().__init__(message)
        self.message, self.col = message, col


@dataclass(frozen=True)
class Compiled:
    """A check that compiled: its text and syntax tree."""

    text: str
    tree: ast.Expression


# --- compile --------------------------------------------------------------------------------------

def compile_check(text, labels: dict | None = None, schema: dict | None = None) -> Compiled:
    """The check `text` parsed and type-checked against `schema` (default: the run summary's);
    `labels` names the keys a mapping field may have in this mission ({"poses": ["fused"]}), so
    `poses.fusd` is an error with a suggestion. Raises CheckError."""
    if not isinstance(text, str):
        raise CheckError("a check is an expression in quotes, e.g. \"collisions == 0\"")
    if len(text) > MAX_CHARS:
        raise CheckError(f"{len(text)} characters: a check has at most {MAX_CHARS}")
    indent = len(text) - len(text.lstrip())         # columns count in the text as written
    try:
        tree = parse(text.strip())
        _check_size(tree)
        _refuse_private_names(tree)
        result = _Checker(schema or SUMMARY, labels or {}).type_of(tree.body)
        if result.kind not in ("bool", "any"):
            raise CheckError(f"a check is a condition (a comparison such as `ticks > 10`); this one is "
                             f"{result.describe()}", _col(tree.body))
    except CheckError as e:
        raise CheckError(e.message, e.col + indent) from None
    return Compiled(text, tree)


def parse(text: str) -> ast.Expression:
    """`text` parsed as one expression, quietly (no SyntaxWarning on stderr); CheckError if it is not."""
    try:
        with warnings.catch_warnings():            # "invalid decimal literal": the error says it, not stderr
            warnings.simplefilter("ignore")
            return ast.parse(text, mode="eval")
    except SyntaxError as e:
        raise CheckError(f"not an expression: {e.msg}", max(0, (e.offset or 1) - 1)) from None
    except (ValueError, RecursionError, MemoryError) as e:       # a NUL byte; nesting the parser refuses
        raise CheckError(f"not an expression: {type(e).__name__}") from None


def _check_size(tree: ast.AST) -> None:
    """Refuse a tree with more than MAX_NODES parts or nested deeper than MAX_DEPTH (iteratively:
    the refusal itself must not recurse)."""
    count, stack = 0, [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise CheckError(f"more than {MAX_NODES} parts: a check is a short condition")
        if depth > MAX_DEPTH:
            raise CheckError(f"nested deeper than {MAX_DEPTH} levels", _col(node))
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _col(node) -> int:
    """Where `node` starts in the check (0-based); for `a.b`, where `b` does."""
    if isinstance(node, ast.Attribute) and getattr(node, "end_col_offset", None) is not None:
        return node.end_col_offset - len(node.attr)  # type: ignore[operator]  # checked not None just before
    return getattr(node, "col_offset", 0)


def _refuse_private_names(tree: ast.AST) -> None:
    """Refuse the first attribute or quoted key that starts with `_` (the way out of any
    sandbox: `__self__`, `__globals__`), before anything else is looked at."""
    found: list = [(n.lineno, _col(n), n.attr, n) for n in ast.walk(tree)
             if isinstance(n, ast.Attribute) and n.attr.startswith("_")]
    found += [(n.slice.lineno, _col(n.slice), n.slice.value, n.slice) for n in ast.walk(tree)
              if isinstance(n, ast.Subscript) and isinstance(n.slice, ast.Constant)
              and isinstance(n.slice.value, str) and n.slice.value.startswith("_")]
    if found:
        _, _, name, node = min(found, key=lambda f: f[:2])
        _refuse_private(name, node)


def _suggest(name: str, names) -> str:
    hint = difflib.get_close_matches(name, list(names), n=1)
    return f" (did you mean '{hint[0]}'?)" if hint else ""


def _is_number(t: Type) -> bool:
    return t.kind in ("num", "int", "bool", "any")


def _container_hint(expr: str, t: Type) -> str:
    """What to compare instead of a mapping or list (`coverage` -> `coverage.fraction`)."""
    if t.kind == "record":
        numeric = [n for n, f in t.fields if f.kind in ("num", "int")]
        return f"; compare one of its fields, e.g. {expr}.{(numeric or [t.fields[0][0]])[0]}" if t.fields else ""
    if t.kind == "list":
        return f"; compare an item ({expr}[0]) or its length (len({expr}))"
    if t.kind == "map":
        return f"; compare one of its values ({expr}.NAME or {expr}['KEY'])"
    return ""


class _Checker:
    """The static type of each part of a check (a Type), or a CheckError where it cannot be."""

    def __init__(self, schema: dict, labels: dict):
        self.schema, self.labels = schema, labels

    def type_of(self, node) -> Type:
        method = getattr(self, "_" + type(node).__name__, None)
        if method is None:
            raise CheckError(f"{_what(node)} is not allowed in a check", _col(node))
        t = method(node)
        if _constant_only(node) and not isinstance(node, ast.Constant):
            _fold(node)                         # refused now, not at the end of the run
        return t

    def _Constant(self, node) -> Type:
        v = node.value
        if isinstance(v, bool):
            return _BOOL
        if isinstance(v, int):
            return _INT
        if isinstance(v, float):
            return _NUM
        if isinstance(v, str):
            return _STR
        if v is None:
            return _NULL
        raise CheckError(f"{type(v).__name__} values are not allowed in a check", _col(node))

    def _Name(self, node) -> Type:
        if node.id in FUNCTIONS:
            raise CheckError(f"'{node.id}' is a function: call it, e.g. {node.id}(...)", _col(node))
        _refuse_private(node.id, node)
        if node.id not in self.schema:
            raise CheckError(f"the summary has no '{node.id}'{_suggest(node.id, self.schema)}", _col(node))
        return self.schema[node.id]

    def _Attribute(self, node) -> Type:
        _refuse_private(node.attr, node)
        base = self.type_of(node.value)
        return self._member(node, base, node.attr, f".{node.attr}")

    def _Subscript(self, node) -> Type:
        base = self.type_of(node.value)
        if isinstance(node.slice, ast.Slice):
            raise CheckError("slices are not allowed in a check", _col(node.slice))
        key = self.type_of(node.slice)
        if base.kind == "list" or base.kind == "str":
            if key.kind not in ("int", "any"):
                raise CheckError(f"{ast.unparse(node.value)} is {base.describe()}: index it with a whole number",
                                 _col(node.slice))
            return (base.item or ANY) if base.kind == "list" else _STR
        if base.kind in ("record", "map"):
            if not isinstance(node.slice, ast.Constant) or not isinstance(node.slice.value, str):
                raise CheckError(f"{ast.unparse(node.value)} is {base.describe()}: its keys are text in quotes",
                                 _col(node.slice))
            _refuse_private(node.slice.value, node.slice)
            return self._member(node, base, node.slice.value, f"[{node.slice.value!r}]")
        if base.kind == "any":
            return ANY
        raise CheckError(f"{ast.unparse(node.value)} is {base.describe()}: it has no items", _col(node))

    def _member(self, node, base: Type, name: str, spelt: str) -> Type:
        """The type of field or key `name` of `base` (a record, a mapping or any)."""
        owner = ast.unparse(node.value)
        if base.kind == "record":
            t = base.field(name)
            if t is None and not base.open:
                names = [n for n, _ in base.fields]
                hint = _suggest(name, names) or f" (it has {', '.join(names[:8])}{', ...' if len(names) > 8 else ''})"
                raise CheckError(f"no '{name}' in {owner}{hint}", _col(node))
            return t or ANY
        if base.kind == "map":
            known = self.labels.get(owner)
            if known is not None and name not in known:
                hint = _suggest(name, known) or f" (this mission's: {', '.join(known) if known else 'none'})"
                raise CheckError(f"no '{name}' in {owner}{hint}", _col(node))
            return base.item or ANY
        if base.kind == "any":
            return ANY
        raise CheckError(f"{owner} is {base.describe()}: it has no {spelt}", _col(node))

    def _UnaryOp(self, node) -> Type:
        t = self.type_of(node.operand)
        if isinstance(node.op, ast.Not):
            return _BOOL
        if isinstance(node.op, (ast.USub, ast.UAdd)) and _is_number(t):
            return t if t.kind != "bool" else _INT
        sign = {ast.USub: "-", ast.UAdd: "+", ast.Invert: "~"}[type(node.op)]
        raise CheckError(f"'{sign}' needs a number, not {t.describe()} ({ast.unparse(node.operand)})", _col(node))

    def _BinOp(self, node) -> Type:
        op = _ARITH.get(type(node.op))
        if op is None:
            raise CheckError(f"the operator of {ast.unparse(node)} is not allowed in a check", _col(node))
        left, right = self.type_of(node.left), self.type_of(node.right)
        if _is_number(left) and _is_number(right):
            both_int = left.kind == "int" and right.kind == "int"
            return ANY if "any" in (left.kind, right.kind) else (_INT if both_int and op != "/" else _NUM)
        if op == "+" and left.kind == right.kind and left.kind in ("str", "list"):
            return left
        if op == "*" and {left.kind, right.kind} in ({"str", "int"}, {"list", "int"}, {"str", "any"}, {"list", "any"}):
            return left if left.kind in ("str", "list") else right
        raise CheckError(f"'{op}' cannot combine {left.describe()} ({ast.unparse(node.left)}) and "
                         f"{right.describe()} ({ast.unparse(node.right)})", _col(node))

    def _BoolOp(self, node) -> Type:
        for value in node.values:
            self.type_of(value)
        return _BOOL

    def _Compare(self, node) -> Type:
        operands = [node.left, *node.comparators]
        types = [self.type_of(o) for o in operands]
        for i, op in enumerate(node.ops):
            (a, ta), (b, tb) = (operands[i], types[i]), (operands[i + 1], types[i + 1])
            if type(op) in _ORDER:
                self._ordered(node, _ORDER[type(op)][0], a, ta, b, tb)
            elif type(op) in _EQUAL:
                self._equated(node, _EQUAL[type(op)][0], a, ta, b, tb)
            else:
                raise CheckError(f"the comparison of {ast.unparse(node)} is not allowed in a check (use < <= > "
                                 ">= == !=)", _col(node))
        return _BOOL

    @staticmethod
    def _ordered(node, op: str, a, ta: Type, b, tb: Type) -> None:
        """`<` and its kin compare two numbers or two texts."""
        for expr, t in ((a, ta), (b, tb)):
            if t.kind in ("record", "map", "list", "null"):
                raise CheckError(f"'{op}' compares numbers, but {ast.unparse(expr)} is {t.describe()}"
                                 + _container_hint(ast.unparse(expr), t), _col(expr))
        if "any" in (ta.kind, tb.kind) or (_is_number(ta) and _is_number(tb)) or ta.kind == tb.kind == "str":
            return
        raise CheckError(f"'{op}' cannot compare {ta.describe()} ({ast.unparse(a)}) with {tb.describe()} "
                         f"({ast.unparse(b)})", _col(node))

    @staticmethod
    def _equated(node, op: str, a, ta: Type, b, tb: Type) -> None:
        """`==` and `!=` take anything alike, and null; a mapping or list against a single value
        is a mistake (`coverage == 0.9`)."""
        scalar = ("num", "int", "bool", "str")
        for (expr, t), (_, other) in (((a, ta), (b, tb)), ((b, tb), (a, ta))):
            if t.kind in ("record", "map", "list") and other.kind in scalar:
                raise CheckError(f"'{op}' compares {ast.unparse(expr)}, {t.describe()}, with a single value"
                                 + _container_hint(ast.unparse(expr), t), _col(expr))
        kinds = {ta.kind, tb.kind}
        if "str" in kinds and "any" not in kinds and kinds & {"num", "int", "bool"}:
            raise CheckError(f"'{op}' compares {ta.describe()} ({ast.unparse(a)}) with {tb.describe()} "
                             f"({ast.unparse(b)}): never equal", _col(node))
        for (expr, t), (other, _) in (((a, ta), (b, tb)), ((b, tb), (a, ta))):
            if t.choices and isinstance(other, ast.Constant) and isinstance(other.value, str) \
                    and other.value not in t.choices:
                raise CheckError(f"{ast.unparse(expr)} is never {other.value!r}{_suggest(other.value, t.choices)} "
                                 f"(it is one of {', '.join(t.choices)})", _col(other))

    def _Call(self, node) -> Type:
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise CheckError(f"only {', '.join(FUNCTIONS)} may be called", _col(node))
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise CheckError(f"{node.func.id}() takes plain arguments", _col(node))
        name, args = node.func.id, [self.type_of(a) for a in node.args]
        return _call_type(node, name, args)


def _call_type(node, name: str, args: list[Type]) -> Type:
    """The result type of a call of an allowed function on arguments of types `args`."""
    spelt = ", ".join(ast.unparse(a) for a in node.args)
    if name in ("abs", "sqrt"):
        if len(args) == 1 and _is_number(args[0]):
            return _NUM if name == "sqrt" else args[0]
        raise CheckError(f"{name}() takes one number, not {name}({spelt})", _col(node))
    if name == "len":
        if len(args) == 1 and args[0].kind in ("list", "str", "map", "record", "any"):
            return _INT
        raise CheckError(f"len() takes one list, text or mapping, not len({spelt})", _col(node))
    if len(args) == 1 and args[0].kind in ("list", "any"):        # min(list), max(list)
        item = args[0].item or ANY
        if _is_number(item) or item.kind == "str":
            return item
    elif len(args) >= 2 and all(_is_number(a) for a in args):
        return ANY if any(a.kind == "any" for a in args) else (_INT if all(a.kind == "int" for a in args) else _NUM)
    raise CheckError(f"{name}() takes numbers or one list of numbers, not {name}({spelt})", _col(node))


def _refuse_private(name: str, node) -> None:
    if name.startswith("_"):
        raise CheckError(f"'{name}': names that start with '_' are not allowed in a check", _col(node))


def _what(node) -> str:
    return {"Lambda": "a lambda", "ListComp": "a comprehension", "GeneratorExp": "a comprehension",
            "NamedExpr": "':='", "IfExp": "'if ... else'", "Starred": "'*'", "List": "a list [...]",
            "Tuple": "a tuple (..., ...)", "Dict": "a mapping {...}", "Set": "a set {...}",
            "JoinedStr": "an f-string"}.get(type(node).__name__,
                                                                                 f"'{type(node).__name__}'")


def _constant_only(node) -> bool:
    """Whether `node` reads nothing of the summary (its value is known at validate): its only
    names are those of the functions it calls."""
    parts = list(ast.walk(node))
    called = {id(n.func) for n in parts if isinstance(n, ast.Call)}
    return all(id(n) in called for n in parts if isinstance(n, ast.Name))


def _fold(node) -> None:
    """Compute a constant part now, so its refusal (a number too large, text too long) is a
    validate error with its column."""
    try:
        _Evaluator({}).value(node)
    except CheckError:
        raise
    except (ArithmeticError, ValueError) as e:       # 1 / 0, sqrt(-1)
        raise CheckError(f"{ast.unparse(node)}: {e}", _col(node)) from None


# --- evaluate -------------------------------------------------------------------------------------

def evaluate_check(compiled: Compiled, summary: dict) -> tuple[bool, list[tuple[str, object]]]:
    """The compiled check's truth on `summary`, and the operands of the comparisons evaluated
    ([("final_pose_error", 0.071)]). Raises CheckError when it cannot be evaluated (a field the
    summary lacks, null compared, a bound passed), ArithmeticError (a division by zero) and
    ValueError (sqrt of a negative number)."""
    ev = _Evaluator(summary)
    return bool(ev.value(compiled.tree.body)), ev.operands


class _Evaluator:
    """The value of each part of a check on plain JSON data (dicts, lists, text, numbers)."""

    def __init__(self, summary: dict):
        self.summary = summary
        self.operands: list = []

    def value(self, node):
        return getattr(self, "_" + type(node).__name__)(node)

    def _Constant(self, node):
        return node.value

    def _Name(self, node):
        if node.id not in self.summary:
            given = " (this run did not give it)" if node.id in SUMMARY else ""
            raise CheckError(f"the summary has no '{node.id}'{given}", _col(node))
        return self.summary[node.id]

    def _Attribute(self, node):
        return self._member(node, self.value(node.value), node.attr)

    def _Subscript(self, node):
        base, key = self.value(node.value), self.value(node.slice)
        if isinstance(base, dict):
            return self._member(node, base, key)
        if isinstance(base, (list, str)) and isinstance(key, int) and not isinstance(key, bool):
            if not -len(base) <= key < len(base):
                raise CheckError(f"{ast.unparse(node.value)} has {len(base)} items, no [{key}]", _col(node))
            return base[key]
        raise CheckError(f"{ast.unparse(node.value)} has no [{key!r}]", _col(node))

    @staticmethod
    def _member(node, base, key):
        owner = ast.unparse(node.value)
        if not isinstance(base, dict):
            raise CheckError(f"{owner} is {_kind(base)}: it has no '{key}'", _col(node))
        if not isinstance(key, str) or key.startswith("_") or key not in base:
            raise CheckError(f"no '{key}' in {owner}", _col(node))
        return base[key]

    def _UnaryOp(self, node):
        v = self.value(node.operand)
        if isinstance(node.op, ast.Not):
            return not v
        _need_number(v, node.operand)
        return -v if isinstance(node.op, ast.USub) else +v

    def _BinOp(self, node):
        left, right = self.value(node.left), self.value(node.right)
        return _arith(_ARITH[type(node.op)], left, right, node)

    def _BoolOp(self, node):
        is_and = isinstance(node.op, ast.And)
        for value in node.values:                  # short-circuit: `x != None and x < 1` is safe
            if bool(self.value(value)) != is_and:
                return not is_and
        return is_and

    def _Compare(self, node):
        operands = [node.left, *node.comparators]
        left = self.value(node.left)
        self._note(node.left, left)
        for i, op in enumerate(node.ops):
            right = self.value(operands[i + 1])
            self._note(operands[i + 1], right)
            name, fn = (_ORDER | _EQUAL)[type(op)]
            if type(op) in _ORDER:
                _orderable(name, (left, operands[i]), (right, operands[i + 1]), node)
            if not fn(left, right):
                return False
            left = right
        return True

    def _note(self, node, value) -> None:
        """Keep a comparison's operand for the failure message (constants say nothing new)."""
        if not isinstance(node, ast.Constant):
            entry = (ast.unparse(node), value)
            if entry not in self.operands:
                self.operands.append(entry)

    def _Call(self, node):
        args = [self.value(a) for a in node.args]
        name = node.func.id
        if name == "len":
            if not isinstance(args[0], (list, str, dict)):
                raise CheckError(f"len() of {_kind(args[0])} ({ast.unparse(node.args[0])})", _col(node))
            return len(args[0])
        if name in ("abs", "sqrt"):
            _need_number(args[0], node.args[0])
            return abs(args[0]) if name == "abs" else math.sqrt(args[0])
        values = args[0] if len(args) == 1 else args
        if not isinstance(values, list) or not values:
            raise CheckError(f"{name}() of {_kind(values)} ({ast.unparse(node.args[0])})", _col(node))
        for v in values:
            if not isinstance(v, str):
                _need_number(v, node)
        try:
            return (min if name == "min" else max)(values)
        except TypeError:
            raise CheckError(f"{name}() of values that do not compare ({ast.unparse(node)})", _col(node)) from None


def _kind(v) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", int: "a number", float: "a number", str: "text", list: "a list",
            dict: "a mapping"}.get(type(v), type(v).__name__)


def _need_number(v, node) -> None:
    if not isinstance(v, (int, float)):
        raise CheckError(f"{ast.unparse(node)} is {_kind(v)}, not a number", _col(node))


def _orderable(op: str, left: tuple, right: tuple, node) -> None:
    """Refuse `<` between values that do not order (null, mappings, a number and text); `left`
    and `right` are (value, its node), named in the message."""
    for v, n in (left, right):
        if v is None or isinstance(v, (dict, list)):
            raise CheckError(f"'{op}': {ast.unparse(n)} is {_kind(v)}", _col(n))
    a, b = left[0], right[0]
    if not (isinstance(a, (int, float)) and isinstance(b, (int, float)) or isinstance(a, str) and isinstance(b, str)):
        raise CheckError(f"'{op}' cannot compare {_kind(a)} ({ast.unparse(left[1])}) with {_kind(b)} "
                         f"({ast.unparse(right[1])})", _col(node))


def _arith(op: str, a, b, node):
    """a op b within the bounds (numbers up to MAX_NUMBER, text and lists up to MAX_LENGTH)."""
    if isinstance(a, (str, list)) or isinstance(b, (str, list)):
        return _sequence(op, a, b, node)
    _need_number(a, node.left)
    _need_number(b, node.right)
    if op == "**":
        _bounded_power(a, b, node)
    result = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv,
              "//": operator.floordiv, "%": operator.mod, "**": operator.pow}[op](a, b)
    if isinstance(result, complex):
        raise CheckError(f"{ast.unparse(node)} is not a real number", _col(node))
    too_large = not math.isfinite(result) if isinstance(result, float) else abs(result) > MAX_NUMBER
    if too_large:
        raise CheckError(f"{ast.unparse(node)}: the result exceeds {MAX_NUMBER:g}", _col(node))
    return result


def _bounded_power(base, exponent, node) -> None:
    """Refuse base ** exponent before computing it when its magnitude would exceed MAX_NUMBER."""
    if abs(base) <= 1 or exponent <= 0:
        return
    if exponent * math.log10(abs(base)) > math.log10(MAX_NUMBER):
        raise CheckError(f"{ast.unparse(node)}: the result would exceed {MAX_NUMBER:g}", _col(node))


def _sequence(op: str, a, b, node):
    """Text or lists joined by + or repeated by *, at most MAX_LENGTH long."""
    if op == "+" and type(a) is type(b) and isinstance(a, (str, list)):
        n = len(a) + len(b)
    elif op == "*" and isinstance(a, (str, list)) and isinstance(b, int) and not isinstance(b, bool):
        n = len(a) * max(b, 0)
    elif op == "*" and isinstance(b, (str, list)) and isinstance(a, int) and not isinstance(a, bool):
        n = len(b) * max(a, 0)
    else:
        raise CheckError(f"'{op}' cannot combine {_kind(a)} and {_kind(b)} ({ast.unparse(node)})", _col(node))
    if n > MAX_LENGTH:
        raise CheckError(f"{ast.unparse(node)}: {n} long, more than the {MAX_LENGTH} a check may build", _col(node))
    return a + b if op == "+" else a * b
