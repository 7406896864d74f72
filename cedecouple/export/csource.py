"""C sources of an FMU and their build: CasADi's code generator writes ``model.c`` (the
model's functions), the FMI 2.0 template ``fmi2_template.c`` gets the sizes, value
references and tables of one model, and the system's C compiler builds the shared
library. No Python runs in the FMU."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import casadi as ca

from ..errors import ExportError
from .layout import KIND_CODES, FmuLayout

__all__ = ["write_sources", "find_compiler", "build_library"]

TEMPLATE = Path(__file__).with_name("fmi2_template.c")
ALGEBRAIC = Path(__file__).with_name("fmi2_algebraic.c")
TRANSITIONS = Path(__file__).with_name("fmi2_transitions.c")
INITIAL = Path(__file__).with_name("fmi2_initial.c")
PARAMETERS = Path(__file__).with_name("fmi2_parameters.c")
STATES = Path(__file__).with_name("fmi2_states.c")
UNSUPPORTED = Path(__file__).with_name("fmi2_unsupported.c")


def c_string(text: str) -> str:
    """A C string literal (UTF-8, non-ASCII and control bytes as octal escapes)."""
    out = []
    for b in str(text).encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127:
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _array(ctype: str, name: str, size: str, items: list[str]) -> str:
    body = ", ".join(items) if items else "0"
    return f"static const {ctype} {name}[ALLOC({size})] = {{{body}}};"


def _defines(lay: FmuLayout, funcs: list[ca.Function], guid: str) -> str:
    sizes = {"SZ_ARG": max(f.sz_arg() for f in funcs), "SZ_RES": max(f.sz_res() for f in funcs),
             "SZ_IW": max(f.sz_iw() for f in funcs), "SZ_W": max(f.sz_w() for f in funcs)}
    lines = [f"#define MODEL_GUID {c_string(guid)}",
             f"#define NX {lay.nx}", f"#define NZ {len(lay.alg_names)}", f"#define NP {lay.n_p}", f"#define NE {lay.ne}",
             f"#define NE_ALL {len(lay.e_start)}", f"#define NA {lay.n_actions}",
             f"#define NW {len(lay.init_unknowns)}",
             f"#define INIT_UNKNOWNS {c_string(', '.join(lay.init_unknowns) or 'none')}",
             f"#define MAX_CASCADE {lay.max_cascade}",
             f"#define NG {len(lay.crossings)}",
             f"#define NV {len(lay.value_names)}", f"#define NB {len(lay.bound_names)}",
             f"#define NT {funcs[3].size1_out(0)}", f"#define N_CHECKS {len(lay.checks)}"]
    lines += [f"#define {k} {v}" for k, v in sizes.items()]
    lines += [f"#define VR_{k} {v}u" for k, v in lay.offsets.items()]
    return "\n".join(lines)


def _tables(lay: FmuLayout, state_names: list[str]) -> str:
    r = repr
    rows = [
        _array("double", "P_START", "NP", [r(float(v)) for v in lay.p_start]),
        _array("double", "X_NOMINAL", "NX", [r(float(v)) for v in lay.x_nominal]),
        _array("char*", "STATE_NAME", "NX", [c_string(n) for n in state_names]),
        _array("char*", "ALG_NAME", "NZ", [c_string(n) for n in lay.alg_names]),
        _array("char*", "COND_NAME", "NG", [c_string(c.name) for c in lay.crossings]),
        _array("int", "COND_KIND", "NG", [str(KIND_CODES[c.kind.value]) for c in lay.crossings]),
        _array("int", "COND_SLOT", "NG", [str(-1 if c.event_slot is None else c.event_slot)
                                          for c in lay.crossings]),
        _array("int", "COND_DIRECTION", "NG", [str(c.direction) for c in lay.crossings]),
        _array("int", "COND_ACTION", "NG", [str(-1 if c.action is None else c.action)
                                            for c in lay.crossings]),
        _array("double", "E_START", "NE_ALL", [r(float(v)) for v in lay.e_start]),
        *_guard_tables(lay),
        _array("cdc_fn", "ACTIONS", "NA", [f"cdc_action_{k}" for k in range(lay.n_actions)]),
        _array("char*", "CHECK_NAME", "N_CHECKS", [c_string(c[0]) for c in lay.checks]),
        _array("int", "CHECK_IS_BOUND", "N_CHECKS", [str(c[1]) for c in lay.checks]),
        _array("int", "CHECK_INDEX", "N_CHECKS", [str(c[2]) for c in lay.checks]),
        _array("int", "CHECK_KIND", "N_CHECKS", [str(c[3]) for c in lay.checks]),
        _array("double", "CHECK_VALUE", "N_CHECKS", [r(float(c[4])) for c in lay.checks]),
        _array("char*", "P_NAME", "NP", [c_string(n) for n in lay.p_names]),
        _array("int", "P_KIND", "NP", [str(k) for k in lay.p_kind]),
    ]
    return "\n".join(rows)


def _guard_tables(lay: FmuLayout) -> list[str]:
    """Each transition's guard, (slot of e, value) pairs, as one flat table."""
    starts, counts, slots, values = [], [], [], []
    for c in lay.crossings:
        starts.append(str(len(slots)))
        counts.append(str(len(c.guard)))
        slots += [str(int(slot)) for slot, _ in c.guard]
        values += [repr(float(v)) for _, v in c.guard]
    return [_array("int", "GUARD_START", "NG", starts), _array("int", "GUARD_COUNT", "NG", counts),
            _array("int", "GUARD_SLOT", str(len(slots)), slots),
            _array("double", "GUARD_VALUE", str(len(values)), values)]


def write_sources(directory: Path, lay: FmuLayout, funcs: list[ca.Function], guid: str,
                  state_names: list[str]) -> list[str]:
    """Write ``fmu.c``, ``model.c`` and ``model.h`` into ``directory``; their names."""
    directory = Path(directory)
    cg = ca.CodeGenerator("model.c", {"with_header": True, "with_export": False})
    for f in funcs:
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    text = TEMPLATE.read_text(encoding="utf-8")
    text = text.replace("/* @@DEFINES@@ */", _defines(lay, funcs, guid))
    text = text.replace("/* @@TABLES@@ */", _tables(lay, state_names))
    text = text.replace("/* @@ALGEBRAIC@@ */", ALGEBRAIC.read_text(encoding="utf-8"))
    text = text.replace("/* @@TRANSITIONS@@ */", TRANSITIONS.read_text(encoding="utf-8"))
    text = text.replace("/* @@INITIAL@@ */", INITIAL.read_text(encoding="utf-8"))
    text = text.replace("/* @@STATES@@ */", STATES.read_text(encoding="utf-8"))
    text = text.replace("/* @@PARAMETERS@@ */", PARAMETERS.read_text(encoding="utf-8"))
    text = text.replace("/* @@UNSUPPORTED@@ */", UNSUPPORTED.read_text(encoding="utf-8"))
    (directory / "fmu.c").write_text(text, encoding="utf-8")
    return ["fmu.c", "model.c", "model.h"]


def find_compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    cc = os.environ.get("CC")
    if cc:
        if shutil.which(cc.split()[0]) is None:
            raise ExportError(f"the C compiler given by CC ('{cc}') was not found on the PATH")
        return cc
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise ExportError("no C compiler found (looked for $CC, cc, gcc and clang on the PATH): "
                      "an FMU's binary is built at export time; install one (e.g. "
                      "'apt-get install gcc') or set CC")


def build_library(directory: Path, output: Path, extra_flags=()) -> None:
    """Compile ``fmu.c`` and ``model.c`` in ``directory`` into the shared library ``output``."""
    cc = find_compiler()
    cmd = cc.split() + ["-shared", "-fPIC", "-O1", "-fvisibility=hidden", *extra_flags,
                        "-o", str(output), "fmu.c", "model.c", "-lm"]
    try:
        proc = subprocess.run(cmd, cwd=directory, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise ExportError(f"the C compiler failed to run ({' '.join(cmd)}): {err}") from None
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-15:])
        raise ExportError(f"the C compiler failed ({' '.join(cmd)}):\n{tail}")
