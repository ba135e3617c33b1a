"""Every public function and method of the packages has type hints on its parameters and its
return (the ROS-free cores are also type-checked by mypy in tools/test.sh). No ROS here."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'src'


def unhinted(path: Path) -> list[str]:
    """'line name' of each public function or method in the file that lacks a hint."""
    out = []

    def visit(node: ast.AST, owner: str = '') -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef) and not child.name.startswith('_'):
                visit(child, child.name + '.')
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if child.name.startswith('_') and child.name != '__init__':
                    continue
                args = [a for a in child.args.posonlyargs + child.args.args + child.args.kwonlyargs
                        if a.arg not in ('self', 'cls')]
                returns = child.returns is not None or child.name == '__init__'  # (mypy's rule too)
                hinted = all(a.annotation is not None for a in args) and returns
                if not hinted:
                    out.append(f'{child.lineno} {owner}{child.name}')

    visit(ast.parse(path.read_text()))
    return out


def test_every_public_function_has_type_hints():
    sources = [p for p in sorted(SRC.glob('*/*/*.py')) if p.parent.name != 'test']
    assert len(sources) > 50
    missing = {str(p.relative_to(SRC)): unhinted(p) for p in sources}
    assert {path: lines for path, lines in missing.items() if lines} == {}


def test_a_function_without_hints_is_found(tmp_path):
    sample = tmp_path / 'sample.py'
    sample.write_text('def f(x):\n    return x\n\n\nclass A:\n    def g(self, y: int) -> int:\n'
                      '        return y\n\n    def _h(self, z):\n        return z\n')
    assert unhinted(sample) == ['1 f']
