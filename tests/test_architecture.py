"""The import order of docs/ARCHITECTURE.md: no module imports up the stack, and no library
module imports the CLI. Read from the source (ast), so the check needs nothing installed."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "acs_jax"

# longest prefix wins; a module may import modules of its own rank or below
RANKS = {
    "acs_jax.rotation": 0, "acs_jax.atomic": 0, "acs_jax.params": 0, "acs_jax.config": 0, "acs_jax.metrics": 0,
    "acs_jax.recording": 1,
    "acs_jax.io": 2, "acs_jax.sim": 2, "acs_jax.calibration": 2,
    "acs_jax.filter": 3,
    "acs_jax.batch": 4, "acs_jax.tune": 4, "acs_jax.export": 4, "acs_jax.metrics_align": 4,
    "acs_jax.api": 5, "acs_jax.report": 5, "acs_jax.demo": 5, "acs_jax.sim.paper": 5,
    "acs_jax.sim.calibration_procedures": 5,
    "acs_jax.cli": 6, "acs_jax.__main__": 6,
}


def rank(mod: str) -> int | None:
    best = None
    for k, r in RANKS.items():
        if (mod == k or mod.startswith(k + ".")) and (best is None or len(k) > len(best[0])):
            best = (k, r)
    return None if best is None else best[1]


def _modules():
    for f in sorted(PKG.rglob("*.py")):
        parts = f.relative_to(PKG.parent).with_suffix("").parts
        mod = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield mod, f


def _imports(f: Path):
    for n in ast.walk(ast.parse(f.read_text())):
        if isinstance(n, ast.Import):
            yield from (a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            yield n.module
            for a in n.names:  # from acs_jax import filter
                if n.module == "acs_jax":
                    yield f"acs_jax.{a.name}"


def test_every_module_has_a_rank():
    missing = [m for m, _ in _modules() if m != "acs_jax" and rank(m) is None]
    assert not missing, f"modules without a rank in docs/ARCHITECTURE.md: {missing}"


def test_no_module_imports_up_the_stack():
    bad = []
    for mod, f in _modules():
        if mod == "acs_jax":  # the package's lazy re-export of the API
            continue
        r = rank(mod)
        for imp in _imports(f):
            if not imp.startswith("acs_jax.") or imp.split(".")[1] == mod.split(".")[1] and rank(imp) == r:
                continue
            ri = rank(imp)
            if ri is not None and ri > r:
                bad.append(f"{mod} (rank {r}) imports {imp} (rank {ri})")
    assert not bad, "\n".join(bad)


def test_the_rule_can_fail():
    assert rank("acs_jax.filter.step") == 3 and rank("acs_jax.cli.main") == 6
    assert rank("acs_jax.sim.paper") == 5 and rank("acs_jax.sim.sensors") == 2
