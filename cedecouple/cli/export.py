"""``cedecouple export FILE --fmu OUT.fmu [--set NAME=VALUE ...]``: an FMI 2.0 Model
Exchange FMU of a YAML model (see docs/fmu.md)."""

from __future__ import annotations

from .common import add_file_argument, add_option_argument, add_set_argument, check_outputs, prepare

__all__ = ["add_export"]


def add_export(sub) -> None:
    p = sub.add_parser("export", help="export a YAML model as an FMI 2.0 Model Exchange FMU",
                       description="Load FILE, compile it and write an FMI 2.0 Model Exchange "
                       "FMU for Linux x86-64 (its binary built now with the system's C "
                       "compiler, $CC or cc). --set changes the parameters' start values; "
                       "in the FMU a parameter that only sets the start state is fixed, the "
                       "others tunable. A subsystem file (one that exposes ports) exports with "
                       "a warning: its ports are open in the FMU.")
    add_file_argument(p)
    p.add_argument("--fmu", metavar="OUT.fmu", required=True, help="the FMU to write")
    add_set_argument(p, "start values of parameters: a top-level name or a dotted path, the "
                     "value a number in the parameter's unit or a quantity (--set dead_time=10ms)")
    add_option_argument(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run_export)


def run_export(args) -> int:
    from ..export import export_fmu
    from ..io.yamlio import source_files
    system, model, params = prepare(args)
    check_outputs({"--fmu": args.fmu}, source_files(system))
    path = export_fmu(model, args.fmu, params=params, experiment=dict(model.simulation_defaults),
                      description=system.doc)
    if not args.quiet:
        n_in = len(model.input_names)
        print(f"wrote {path}: {model.n_states} states, {len(model.parameter_names) - n_in} "
              f"parameters, {n_in} inputs, {len(model.out_names)} outputs, "
              f"{len(model.crossings)} "
              "event indicators")
    return 0
