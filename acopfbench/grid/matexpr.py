"""The MATLAB-subset expression evaluator of the MATPOWER reader (:mod:`acopfbench.grid.matpower`).

The language: numbers, ``Inf``, ``NaN``, ``pi``; ``+ - * / ^`` and their element-wise forms
``.* ./ .^``; comparisons ``< > <= >= == ~=``; parentheses; ``[a, b]`` lists; ``:`` and
references ``mpc.TABLE`` or ``mpc.TABLE(rows, cols)`` (1-based, logical or ``:`` indices),
evaluated on numpy arrays.  Anything else raises :class:`ExprError` saying what was expected;
the reader turns it into a :class:`~acopfbench.grid.matpower.MatpowerParseError` naming file and line.
"""

from __future__ import annotations

import re

import numpy as np

#: Deepest nesting of parentheses, brackets and unary signs the expression reader accepts (real
#: case files nest two or three levels; the limit keeps the recursive-descent reader far from
#: Python's recursion limit).
MAX_NESTING = 64


_TOKEN = re.compile(
    r"\s*(?:"
    r"(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\.\*|\./|\.\^|<=|>=|==|~=|[-+*/^()<>,:\[\].&|~])"
    r")"
)


class ExprError(ValueError):
    """An expression outside the supported subset, or one that cannot be evaluated."""


def clip(text: str, n: int = 80) -> str:
    """``repr`` of an expression, shortened to ``n`` characters for one-line messages."""
    t = text.strip()
    return repr(t) if len(t) <= n else repr(t[:n]) + f" ... ({len(t)} characters)"


def tokenize(text: str) -> list[tuple[str, str]]:
    tokens, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise ExprError(f"unexpected character {text[pos:].strip()[:1]!r} in {clip(text)}")
        kind = m.lastgroup
        tokens.append((kind, m.group(kind)))
        pos = m.end()
    return tokens


class Parser:
    """Recursive-descent evaluator for the expression subset of the module docstring."""

    def __init__(self, text: str, tables: dict[str, np.ndarray] | None):
        self.text = text
        self.tokens = tokenize(text)
        self.i = 0
        self.tables = tables
        self.depth = 0

    def _nest(self):
        """Enter one level of nesting (parenthesis, bracket, unary sign): at most MAX_NESTING."""
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise ExprError(f"expression nested deeper than {MAX_NESTING} levels (parentheses, brackets or "
                             f"signs) in {clip(self.text)}")

    def peek(self, k: int = 0):
        j = self.i + k
        return self.tokens[j] if j < len(self.tokens) else (None, None)

    def take(self, value: str | None = None):
        tok = self.peek()
        if tok[0] is None:
            raise ExprError(f"unexpected end of expression {clip(self.text)}")
        if value is not None and tok[1] != value:
            raise ExprError(f"expected {value!r} but found {tok[1]!r} in {clip(self.text)}")
        self.i += 1
        return tok

    def at_end(self) -> bool:
        return self.i >= len(self.tokens)

    # grammar ---------------------------------------------------------------------------------
    def expr(self):
        left = self.add()
        op = self.peek()[1]
        if op in ("<", ">", "<=", ">=", "==", "~="):
            self.take()
            right = self.add()
            return {
                "<": np.less, ">": np.greater, "<=": np.less_equal, ">=": np.greater_equal,
                "==": np.equal, "~=": np.not_equal,
            }[op](left, right)
        return left

    def add(self):
        val = self.mul()
        while self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            rhs = self.mul()
            val = val + rhs if op == "+" else val - rhs
        return val

    def mul(self):
        val = self.unary()
        while self.peek()[1] in ("*", "/", ".*", "./"):
            op = self.take()[1]
            rhs = self.unary()
            if op in ("*", ".*"):
                if op == "*" and np.ndim(val) > 0 and np.ndim(rhs) > 0:
                    raise ExprError(f"matrix product of two arrays is not supported in {clip(self.text)}")
                val = val * rhs
            else:
                val = val / rhs
        return val

    def unary(self):
        op = self.peek()[1]
        if op in ("-", "+"):
            self.take()
            self._nest()
            val = self.unary()
            self.depth -= 1
            return -val if op == "-" else val
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek()[1] in ("^", ".^"):
            self.take()
            return np.power(base, self.unary())
        return base

    def atom(self):
        kind, value = self.peek()
        if kind == "num":
            self.take()
            return float(value)
        if kind == "name":
            if value in ("Inf", "inf"):
                self.take()
                return np.inf
            if value in ("NaN", "nan"):
                self.take()
                return np.nan
            if value == "pi":
                self.take()
                return np.pi
            if value == "mpc":
                return self.reference()
            raise ExprError(f"unknown name {value!r} in {clip(self.text)}")
        if value == "(":
            self.take()
            self._nest()
            val = self.expr()
            self.take(")")
            self.depth -= 1
            return val
        if value == "[":
            self.take()
            self._nest()
            items = []
            while self.peek()[1] != "]":
                items.append(self.expr())
                if self.peek()[1] == ",":
                    self.take()
            self.take("]")
            self.depth -= 1
            return np.array(items, dtype=float)
        raise ExprError(f"expected a number, '(' or mpc.TABLE(...) but found {value!r} in {clip(self.text)}")

    def reference(self):
        """``mpc.NAME`` or ``mpc.NAME(rows, cols)`` -> the referenced values."""
        name, rows, cols = self.target()
        table = self.table(name)
        if rows is None:
            return table
        return table[np.ix_(self.index(rows, table.shape[0]), self.index(cols, table.shape[1]))].squeeze()

    def target(self):
        self.take("mpc")
        self.take(".")
        kind, name = self.take()
        if kind != "name":
            raise ExprError(f"expected a field name after 'mpc.' in {clip(self.text)}")
        if self.peek()[1] != "(":
            return name, None, None
        self.take("(")
        rows = self.index_expr()
        self.take(",")
        cols = self.index_expr()
        self.take(")")
        return name, rows, cols

    def index_expr(self):
        if self.peek()[1] == ":" and self.peek(1)[1] in (",", ")"):
            self.take()
            return slice(None)
        return self.expr()

    def table(self, name: str) -> np.ndarray:
        if self.tables is None or name not in self.tables:
            raise ExprError(f"mpc.{name} is used before it is defined")
        return self.tables[name]

    @staticmethod
    def index(idx, n: int) -> np.ndarray:
        if isinstance(idx, slice):
            return np.arange(n)
        arr = np.atleast_1d(np.asarray(idx))
        if arr.dtype == bool:
            if arr.size != n:
                raise ExprError(f"logical index of length {arr.size} for a dimension of size {n}")
            return np.flatnonzero(arr)
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)) or np.any(arr < 1) or np.any(arr > n):
            raise ExprError(f"index {arr.tolist()} out of range 1..{n}")
        return arr.astype(int) - 1


def evaluate(text: str, tables: dict[str, np.ndarray] | None = None):
    """Evaluate one expression of the supported subset (used for table entries and right-hand sides)."""
    p = Parser(text, tables)
    with np.errstate(all="ignore"):  # 1/0, 10^999: inf or NaN, refused by the network's checks
        val = p.expr()
    if not p.at_end():
        raise ExprError(f"unexpected {p.peek()[1]!r} in {clip(text)}")
    return val
