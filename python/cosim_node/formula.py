"""Scene formulas (`eta0 = "1 + 0.1*sin(2*pi*x/L)"`) evaluated on numpy arrays the way
cosim evaluates them (exmex's rules): `^` binds tightest of the binary operators, then
`/`, `*`, `-`, `+` (so `a*b/c` is a*(b/c) and `a+b-c` is a+(b-c)), each from the left;
unary operators and functions bind tighter still (`-2^2` is 4)."""

import re

import numpy as np

_PRIORITY = {"+": 0, "-": 1, "*": 2, "/": 3, "^": 4}
_BINARY = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}
_FUNCTIONS = {
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "ln": np.log, "log": np.log,
    "sqrt": np.sqrt, "abs": np.abs, "tanh": np.tanh, "floor": np.floor,
}
_FUNCTIONS2 = {"min": np.fmin, "max": np.fmax, "atan2": np.arctan2}
_TOKEN = re.compile(r"\s*(?:(\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)|([A-Za-z_]\w*)|(.))")


class Formula:
    """`Formula("1 + 0.1*sin(2*pi*x/L)")(x=x, L=2.0)`: an array shaped like the arguments
    broadcast together. `pi` is bound; the other variables are the caller's."""

    def __init__(self, source: str):
        self.source = source
        self.tokens = [m.groups() for m in _TOKEN.finditer(source.strip())]
        self.pos = 0
        self.variables = set()
        self.tree = self._expression(0)
        if self.pos != len(self.tokens):
            self._fail("unexpected text")
        del self.tokens

    def __call__(self, **values):
        values.setdefault("pi", np.pi)
        missing = self.variables - values.keys()
        if missing:
            raise ValueError(f"formula `{self.source}` needs {', '.join(sorted(missing))}")
        shape = np.broadcast_shapes(*(np.shape(v) for v in values.values()))
        return np.broadcast_to(np.asarray(self.tree(values), dtype=np.float64), shape).copy()

    def uses(self, name: str) -> bool:
        return name in self.variables

    def _fail(self, what):
        raise ValueError(f"cannot parse formula `{self.source}`: {what} at token {self.pos + 1}")

    def _peek(self):
        return self.tokens[self.pos] if self.pos < len(self.tokens) else (None, None, None)

    def _expect(self, symbol):
        if self._peek()[2] != symbol:
            self._fail(f"expected `{symbol}`")
        self.pos += 1

    def _expression(self, lowest):
        left = self._unary()
        while (op := self._peek()[2]) in _PRIORITY and _PRIORITY[op] >= lowest:
            self.pos += 1
            right = self._expression(_PRIORITY[op] + 1)
            left = (lambda f, a, b: lambda v: f(a(v), b(v)))(_BINARY[op], left, right)
        return left

    def _unary(self):
        number, name, symbol = self._peek()
        self.pos += 1
        if symbol in ("-", "+"):
            inner = self._unary()
            return (lambda v: -inner(v)) if symbol == "-" else inner
        if symbol == "(":
            inner = self._expression(0)
            self._expect(")")
            return inner
        if number is not None:
            value = float(number)
            return lambda v: value
        if name in _FUNCTIONS:
            f, inner = _FUNCTIONS[name], self._unary()
            return lambda v: f(inner(v))
        if name in _FUNCTIONS2:
            self._expect("(")
            a = self._expression(0)
            self._expect(",")
            b = self._expression(0)
            self._expect(")")
            f = _FUNCTIONS2[name]
            return lambda v: f(a(v), b(v))
        if name is not None:
            self.variables.add(name)
            return lambda v: v[name]
        self.pos -= 1
        self._fail("expected a number, a variable, a function or `(`")
