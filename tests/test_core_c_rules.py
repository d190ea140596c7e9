"""ECU rules the compiler can check beyond `make lint`: no recursion (the call graph
of csrc/ is acyclic, indirect calls of the test tables included) and a small, static
worst-case stack for hd_step."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from hybridiag import systems

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "csrc"
STACK_LIMIT = 1024  # bytes for hd_step and everything it calls


def _compile(tmp: Path) -> tuple[dict[str, int], dict[str, set[str]]]:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    stack: dict[str, int] = {}
    nodes: dict[str, dict[str, str]] = {}  # file -> {name: key}
    raw_edges: list[tuple[str, str, str]] = []
    for src in sorted(CSRC.glob("*.c")):
        obj = tmp / (src.stem + ".o")
        p = subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-fstack-usage", "-fcallgraph-info",
                            f"-I{CSRC}", "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        if p.returncode != 0:
            pytest.skip(f"compiler lacks -fcallgraph-info: {p.stderr.strip()[:200]}")
        su = obj.with_suffix(".su").read_text()
        for line in su.splitlines():
            where, size, kind = line.split("\t")
            name = where.rsplit(":", 1)[-1]
            assert kind.strip() == "static", f"{where}: dynamic stack ({kind})"
            stack[f"{src.name}:{name}"] = int(size)
        ci = obj.with_suffix(".ci").read_text()
        local = {}  # node title -> key "file.c:name" for the functions defined in this file
        for m in re.finditer(r'node: \{ title: "([^"]+)" label: "([^\\"]*)\\n([^:"]+):', ci):
            if Path(m.group(3)).name == src.name:
                local[m.group(1)] = f"{src.name}:{m.group(2)}"  # static ones are titled path:name
        nodes[src.name] = local
        for m in re.finditer(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', ci):
            raw_edges.append((src.name, m.group(1), m.group(2)))
    globals_ = {t: key for local in nodes.values() for t, key in local.items() if ":" not in t}
    # the residual generators and trackers the generated tables (hd_registry.c) point to
    wanted = {f"hd_{s.name}.c:hd_{s.name}_{t.name}{x}" for s in systems.all_specs() for t in s.tests
              for x in ("", "_track") if x == "" or t.track}
    tables = {key for local in nodes.values() for key in local.values() if key in wanted}
    assert tables == wanted, sorted(wanted - tables)
    edges: dict[str, set[str]] = {}
    for f, a, b in raw_edges:
        src = nodes[f].get(a, globals_.get(a, a))
        if b == "__indirect_call":
            targets = tables  # the residual generators and trackers of the test tables
        else:
            targets = {nodes[f].get(b, globals_.get(b, b))}
        edges.setdefault(src, set()).update(targets)
    return stack, edges


def test_no_recursion_and_small_static_stack(tmp_path):
    stack, edges = _compile(tmp_path)
    state: dict[str, int] = {}  # 1 = on the path, 2 = done
    depth: dict[str, int] = {}

    def visit(root: str) -> int:
        todo = [(root, iter(sorted(edges.get(root, ()))))]
        state[root] = 1
        while todo:
            node, it = todo[-1]
            nxt = next(it, None)
            if nxt is None:
                todo.pop()
                state[node] = 2
                depth[node] = stack.get(node, 0) + max((depth[c] for c in edges.get(node, ())), default=0)
                continue
            assert state.get(nxt) != 1, f"recursion through {nxt} (from {node})"
            if state.get(nxt) is None:
                state[nxt] = 1
                todo.append((nxt, iter(sorted(edges.get(nxt, ())))))
        return depth[root]

    for f in sorted(set(stack) | set(edges)):
        if state.get(f) is None:
            visit(f)
    worst = depth["hd_runtime.c:hd_step"]
    print(f"hd_step worst-case stack {worst} bytes")
    assert 0 < worst <= STACK_LIMIT, f"hd_step needs {worst} bytes of stack"
    assert depth["hd_runtime.c:hd_run"] <= STACK_LIMIT + 64
