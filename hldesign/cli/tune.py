"""``hldesign tune``: tune suspension stiffness and damping against the clearance limits.

Default question (robust): at each speed, on track of the German spectrum over the
modelled route, the probability that any gap reaches its clearance in one crossing
stays below ``--probability``; constraint formulation ``sample`` (``--realisations``
tracks per speed) or ``spectral``; ``--constraint path --seeds 0 1`` is the nominal
problem on fixed realisations.  Default design basis (docs/tuning.md, "Design basis"):
``--parameters kisilowski2020_stiff --track-gain 0.25``, named in the output; the seed's
is ``--parameters kisilowski2020 --track-gain 1``.  ``--verify`` runs unseen tracks per speed at
``--verify-dt`` in parallel workers: ``--verify-level spec`` (default) the 3 000 per case
that show P <= 1e-3 at 95 % confidence when none fails (ceil(-ln 0.05 / p)),
``--verify-level quick`` 200, ``--verify-realisations N`` exactly N; the work is
estimated (one timed crossing per case) before it starts, and the verdict names the
level shown.

Before any work: options are checked, the output directory is created and tested for
writability, and the memory of the crossings with their sensitivities is estimated
(refused above the limit, exit 2).  Progress goes to stderr; the table and the written
files to stdout.  Exit codes: 0 feasible (and, with ``--verify``, no contact), 1 no
feasible design or contact in verification, 2 bad input / refused, 130 interrupted.
"""

from __future__ import annotations

from hldesign.cli.common import (
    DEFAULT_SEED,
    OUTPUT_DIR_HELP,
    add_figure_options,
    add_speeds_option,
    add_transverse_modes_option,
    executor_choices,
    fmt,
)

#: The constraint formulations (the built-in names of :mod:`hldesign.design.registry`,
#: spelled out here: importing :mod:`hldesign.design` pulls scipy.signal, 1.5 s of CPU for
#: ``hldesign tune --help``; ``tests/test_robust_first_hour.py`` checks that the two agree).
CONSTRAINTS = ("sample", "spectral", "path", "ks")

#: The default design basis, ``hldesign.design.problem.DESIGN_BASIS`` spelled out for the
#: same reason (``tests/test_cli_tune.py`` checks that the two agree): the guideway with
#: EI x 6 (``kisilowski2020_stiff``) built to 0.25 x the German spectrum's amplitudes.
DEFAULT_PARAMETERS, DEFAULT_TRACK_GAIN = "kisilowski2020_stiff", 0.25

#: Clearance limits ``--vertical-limit`` / ``--lateral-limit`` accept [mm]: a 1:100 scaled
#: rig's 0.02 mm up to 100 mm (8000 is metres typed as mm, or a typo).
LIMIT_RANGE_MM = (1e-3, 100.0)
#: Ranges of the numeric options (checked before any work; a value outside is a typo).
TUNE_BOUNDS = {
    "speeds": (1.0, 4000.0), "seed": (0, 2**32 - 1), "seeds": (0, 2**32 - 1),
    "realisations": (3, 10_000), "verify_realisations": (1, 1_000_000),
    "max_iter": (1, 100_000), "max_rounds": (1, 1000), "max_seconds": (1e-3, 1e7),
    "dt": (1e-7, 0.1), "verify_dt": (1e-7, 0.1), "distance": (1e-3, 1e6),
    "margin": (0.0, 0.99),
}
#: Smallest admissible contact probability per crossing [-].
MIN_PROBABILITY = 1e-9


def register(subparsers):
    p = subparsers.add_parser("tune", help="optimal suspension design against the clearance limits")
    p.add_argument("output", nargs="?", default=None, metavar="OUTPUT",
                   help="output directory (JSON, tuned parameter set, figures); "
                        "same as --output-dir")
    p.add_argument("--output-dir", default=None, metavar="DIR",
                   help="directory for the tuning result (JSON, tuned parameter set, figures; "
                        f"the same as the positional OUTPUT); {OUTPUT_DIR_HELP}")
    p.add_argument("--parameters", default=DEFAULT_PARAMETERS, metavar="NAME|FILE.toml",
                   help="built-in parameter set or TOML file (default: the design basis "
                        f"{DEFAULT_PARAMETERS}, Table 2's guideway with EI x 6; the seed's "
                        "set: kisilowski2020)")
    p.add_argument("--layout", choices=("3d", "vertical", "lateral"), default="3d",
                   help="model degrees of freedom (default: 3d)")
    p.add_argument("--magnets", choices=("linear", "ems", "eds"), default="linear",
                   help="linear primary, EMS magnets or the SC-EDS primary (needs an [eds] "
                        "section; default: linear)")
    p.add_argument("--guideway", choices=("flexible", "rigid"), default="flexible",
                   help="flexible spans or a rigid guideway (default: flexible)")
    add_transverse_modes_option(p)
    add_speeds_option(p, default=(1000.0, 2000.0), help_extra=" of the load cases")
    p.add_argument("--level", choices=("low", "high"), default="low",
                   help="German high-speed spectrum, low or high interference (default: low)")
    p.add_argument("--constraint", choices=CONSTRAINTS, default="sample",
                   help="constraint formulation: sample (robust, default), spectral, path "
                        "(every sample of --seeds), ks (KS aggregate of --seeds)")
    p.add_argument("--probability", metavar="P", type=float, default=1e-3,
                   help="admissible P(any gap reaches its clearance) per crossing "
                        "(default: 1e-3)")
    p.add_argument("--realisations", metavar="N", type=int, default=10,
                   help="sample formulation: track realisations per speed (default: 10)")
    p.add_argument("--seed", metavar="N", type=int, default=DEFAULT_SEED,
                   help="root of the sample realisations' seeds (default: "
                        f"{DEFAULT_SEED}, as in every command; the measurements in "
                        "docs/tuning.md used 0)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1], metavar="SEED",
                   help="path / ks formulations: the fixed realisations (default: 0 1)")
    p.add_argument("--margin", metavar="FRACTION", type=float, default=0.0,
                   help="fraction of each clearance kept free, 0..1 (default: 0)")
    p.add_argument("--dt", metavar="S", type=float, default=5e-4,
                   help="RK4 step of the tuning runs in s (default: 5e-4)")
    p.add_argument("--distance", metavar="M", type=float, default=None,
                   help="run length [m] (default: the whole guideway)")
    p.add_argument("--variables", nargs="+", default=None, metavar="NAME",
                   help="design variables (default: primary and secondary stiffness/damping)")
    p.add_argument("--vertical-limit", type=float, default=None, metavar="MM",
                   help="vertical clearance limit [mm] (default magnets.vertical_clearance)")
    p.add_argument("--lateral-limit", type=float, default=None, metavar="MM",
                   help="lateral clearance limit [mm] (default magnets.lateral_clearance)")
    p.add_argument("--no-design-limits", action="store_true",
                   help="ignore the [design] limits of the parameter set")
    p.add_argument("--no-force-capacity", action="store_true",
                   help="keep the other [design] limits but not the magnet force capacity "
                        "(design.magnet_force_capacity: force demand <= capacity per magnet set "
                        "and direction, an attractive magnet cannot push)")
    p.add_argument("--comfort", choices=("iso2631", "sperling"), default="iso2631",
                   help="objective: ISO 2631-1 weighted r.m.s. (default) or Sperling Wz")
    p.add_argument("--hessian", choices=("gauss-newton", "limited-memory"),
                   default="gauss-newton", help="IPOPT Hessian of the objective")
    p.add_argument("--max-iter", metavar="N", type=int, default=60,
                   help="IPOPT iterations per round (default: 60)")
    p.add_argument("--max-rounds", metavar="N", type=int, default=8,
                   help="IPOPT rounds at most (default: 8)")
    p.add_argument("--max-seconds", metavar="S", type=float, default=300.0,
                   help="no new IPOPT round after this many seconds (default: 300)")
    p.add_argument("--executor", choices=executor_choices(), default="processes",
                   help="where the crossings run (default: processes)")
    p.add_argument("--workers", metavar="N", type=int, default=None,
                   help="worker processes (default: cores)")
    p.add_argument("--memory-limit", default=None, metavar="SIZE",
                   help="memory budget, e.g. 4G (default: half the available memory)")
    p.add_argument("--verify", action="store_true",
                   help="Monte Carlo on unseen realisations (and CVODES vs RK4)")
    p.add_argument("--verify-level", choices=("spec", "quick"), default="spec",
                   help="--verify size: spec = ceil(-ln 0.05 / p) realisations per case "
                        "(3 000 for p = 1e-3: 0 failures show P <= p at 95 %%), quick = 200 "
                        "(default: spec)")
    p.add_argument("--verify-realisations", type=int, default=None, metavar="M",
                   help="unseen realisations per case for --verify (overrides "
                        "--verify-level)")
    p.add_argument("--verify-other-tracks", type=int, default=50, metavar="N",
                   help="--verify also runs N unseen realisations per speed of the track types "
                        "not tuned for (events, long-wave): strokes, ride, transients "
                        "(default: 50; 0: off)")
    p.add_argument("--track-cases", nargs="+", choices=("random", "events", "long-wave"),
                   default=["random"], metavar="TRACK",
                   help="track types of the load cases: random, events, long-wave (default: "
                        "random)")
    p.add_argument("--track-gain", type=float, default=DEFAULT_TRACK_GAIN, metavar="G",
                   help="amplitude factor on the German spectrum's profile and alignment "
                        "(PSD x G^2): the guideway's geometric quality relative to the "
                        f"published railway spectrum (default: the design basis's "
                        f"{DEFAULT_TRACK_GAIN:g}, 0.95 mm r.m.s. vertical / 0.69 mm alignment on "
                        "German low; the seed's basis: --parameters kisilowski2020 "
                        "--track-gain 1)")
    p.add_argument("--active", choices=("skyhook", "lqg"), default=None,
                   help="co-design an active secondary: tune the best passive design, then "
                        "the passive k/c with the skyhook gains (skyhook) or with LQG "
                        "controllers of five (gap, force) weight pairs (lqg) under the same "
                        "limits plus actuator.force_limit; report both (codesign.json)")
    p.add_argument("--verify-dt", metavar="S", type=float, default=1e-4,
                   help="RK4 step of the verification runs in s (default: 1e-4)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_figure_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run's files in a non-empty --output-dir (OUTPUT)")
    p.set_defaults(func=run)


def _check(args):
    """Refuse bad options (one-line :class:`~hldesign.errors.HLDesignError`), apply the
    memory limit; the writable output directory."""
    from hldesign.errors import HLDesignError

    _check_bounds(args)
    for ok, msg in _value_checks(args):
        if not ok:
            raise HLDesignError(msg)
    if args.executor != "serial" and args.workers is not None:
        from hldesign.execution import check_local_workers

        check_local_workers(args.workers, "--workers")
    if args.memory_limit is not None:
        from hldesign.resources import set_memory_limit

        set_memory_limit(args.memory_limit)
    return _check_output(args)


def _check_bounds(args) -> None:
    """The options' whole ranges (:data:`TUNE_BOUNDS`: 1e300, nan, 170 digits)."""
    from hldesign.errors import HLDesignError

    for opt, (lo, hi) in TUNE_BOUNDS.items():
        v = getattr(args, opt)
        values = v if isinstance(v, list) else [v]
        for x in values:
            if x is not None and not (lo <= x <= hi):   # False for nan
                raise HLDesignError(f"--{opt.replace('_', '-')} {fmt(x)}: must lie in "
                                    f"{fmt(lo)}..{fmt(hi)}")


def _value_checks(args) -> list:
    """``[(ok, message)]`` of the options' values, in the order they are refused."""
    checks = [(0.0 <= args.margin < 1.0, f"--margin {args.margin:g}: must be in [0, 1)"),
              (args.dt > 0, f"--dt {args.dt:g}: must be > 0 s"),
              (args.max_iter >= 1, f"--max-iter {args.max_iter}: must be >= 1"),
              (args.max_rounds >= 1, f"--max-rounds {args.max_rounds}: must be >= 1"),
              (args.max_seconds > 0, f"--max-seconds {args.max_seconds:g}: must be > 0"),
              (0 < args.probability < 0.5,
               f"--probability {fmt(args.probability)}: must be in (0, 0.5)"),
              (args.realisations >= 3, f"--realisations {args.realisations}: must be >= 3"),
              (args.verify_realisations is None or args.verify_realisations >= 1,
               f"--verify-realisations {args.verify_realisations}: must be >= 1"),
              (args.verify_dt > 0, f"--verify-dt {args.verify_dt:g}: must be > 0 s"),
              (all(v > 0 for v in args.speeds), "--speeds: speeds must be > 0 km/h"),
              (args.distance is None or args.distance > 0,
               f"--distance {args.distance}: must be > 0 m")]
    lo, hi = LIMIT_RANGE_MM
    for opt in ("vertical_limit", "lateral_limit"):
        v = getattr(args, opt)
        checks.append((v is None or lo <= v <= hi,
                       f"--{opt.replace('_', '-')} {fmt(v)}: a clearance limit in mm must lie in "
                       f"{lo:g}..{hi:g} mm (the built-in magnets: 8 mm vertical, 2 mm lateral; "
                       "give mm, not m or um)"))
    plo = MIN_PROBABILITY
    checks.append((args.probability >= plo,
                   f"--probability {fmt(args.probability)}: below {plo:g} per crossing no "
                   "sample or spectral estimate resolves it; give a probability in "
                   f"[{plo:g}, 0.5)"))
    if args.variables:
        seen = [n for i, n in enumerate(args.variables) if n in args.variables[:i]]
        checks.append((not seen, f"--variables: {seen[0] if seen else ''} given twice; "
                                 "give each design variable once"))
    return checks


def _check_output(args):
    """The one output directory (OUTPUT or ``--output-dir``), checked writable."""
    from hldesign.design.result import check_writable
    from hldesign.errors import HLDesignError

    if args.output and args.output_dir and args.output != args.output_dir:
        raise HLDesignError(f"two output directories: {args.output!r} and --output-dir "
                            f"{args.output_dir!r}; give one")
    args.output = args.output or args.output_dir
    if not args.output:
        raise HLDesignError("no output directory: give OUTPUT or --output-dir DIR")
    return check_writable(args.output, force=args.force)


def check_budget(pr, models, n_var) -> None:
    """Refuse (exit 2) a problem whose crossings with sensitivities do not fit in memory."""
    from hldesign.resources import check_memory
    from hldesign.simulation.simulate import default_run

    m = models[0]
    _, dist = default_run(m)
    q = pr.question
    dist = q.distance or dist
    n_cross = len(q.speeds_kmh) * len(q.variants) * (
        pr.formulation.realisations if pr.statistical else max(1, len(q.seeds)))
    steps = sum(dist / (v / 3.6 * q.dt) for v in q.speeds_kmh) * n_cross / len(q.speeds_kmh)
    per_step = (m.nx + len(m.output_names)) * (1 + n_var) * 8 * 3  # states, outputs, copies
    check_memory(steps * per_step,
                 f"tuning {n_cross} crossings over {dist:g} m at dt {q.dt:g} s "
                 f"({steps:.3g} steps x {m.nx} states x {1 + n_var} sensitivities)",
                 "use a larger --dt, a shorter --distance or fewer --realisations")


def _problem(args):
    from hldesign.design import TuningProblem

    return TuningProblem(parameters=args.parameters, layout=args.layout, magnets=args.magnets,
                         guideway=args.guideway, speeds_kmh=tuple(args.speeds),
                         transverse_modes_per_span=args.transverse_modes,
                         seeds=tuple(args.seeds), level=args.level, margin=args.margin,
                         track_gain=args.track_gain,
                         dt=args.dt, distance=args.distance, constraint=args.constraint,
                         hessian=args.hessian, max_iter=args.max_iter, objective=args.comfort,
                         realisations=args.realisations, probability=args.probability,
                         sample_seed=args.seed, design_limits=not args.no_design_limits,
                         force_capacity=not args.no_force_capacity,
                         max_rounds=args.max_rounds, max_seconds=args.max_seconds,
                         executor=args.executor, workers=args.workers,
                         track_cases=tuple(dict.fromkeys(args.track_cases)))


def _variables(args, model):
    from hldesign.design.problem import DesignVariable, default_variables
    from hldesign.errors import HLDesignError

    defaults = {v.name: v for v in default_variables(model)}
    if not args.variables:
        return list(defaults.values())
    out = []
    for n in args.variables:
        if n in defaults:
            out.append(defaults[n])
            continue
        i = model.parameter_index(n)  # ParameterError (exit 2) for unknown names
        v0 = float(model.parameter_values[i])
        if not v0 > 0:
            raise HLDesignError(f"--variables {n}: nominal value {v0!r} is not positive")
        out.append(DesignVariable(n, 0.2 * v0, 5.0 * v0, v0))
    return out


def _limits(args, model):
    from hldesign.design.channels import default_channels

    if args.vertical_limit is None and args.lateral_limit is None:
        return None
    lim, _ = default_channels(model)
    for n in lim:
        for kind in ("vertical", "lateral"):
            v = getattr(args, f"{kind}_limit")
            if v is not None and n.startswith(f"gap_{kind}_"):
                lim[n] = 1e-3 * v
    return lim


def run(args) -> int:
    from dataclasses import replace

    from hldesign.design.cases import build_models
    from hldesign.execution import make_executor

    out = _check(args)

    from hldesign.cli.progress import lines

    say = lines(args.quiet)

    pr = _problem(args)
    from hldesign.design.problem import design_basis

    say(design_basis(pr)["text"])
    models = build_models(pr)
    pr = replace(pr, limits=_limits(args, models[0]), variables=_variables(args, models[0]))
    check_budget(pr, models, len(pr.question.variables))
    ex = make_executor(args.executor, workers=args.workers)
    try:
        if args.active:
            return _codesign_and_write(args, pr, out, ex, say)
        return _tune_and_write(args, pr, out, ex, say)
    except KeyboardInterrupt:
        ex.abandon()  # do not wait for the workers' running crossings: exit now
        raise
    finally:
        ex.close()


def _tune_and_write(args, pr, out, ex, say) -> int:
    from hldesign.design import save_result, tune

    res = tune(pr, progress=say, executor=ex)
    rc = 0 if res.feasible else 1
    interrupted = False
    try:
        if args.verify:
            from hldesign.design.verify import verify

            ver = verify(res, pr, progress=say, monte_carlo_n=args.verify_realisations,
                         executor=ex, level=args.verify_level, fine_dt=None,
                         other_n=args.verify_other_tracks)
            if ver.get("monte_carlo", {}).get("any_contact"):
                rc = 1
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:  # the tuning result is written even if the verification is interrupted,
        # without figures (exit within 2 s) and marked: it does not look complete
        from hldesign.interrupts import interrupted as signal_arrived

        interrupted = interrupted or signal_arrived()
        print(table(res))
        files = save_result(res, out, force=True, figures=not (args.no_figures or interrupted),
                            parameters=args.parameters, fmt=args.figure_format, dpi=args.dpi)
        if interrupted:
            from hldesign.atomic import write_atomic
            from hldesign.cli.common import INCOMPLETE_MARKER

            files.append(write_atomic(out / INCOMPLETE_MARKER,
                                      "the verification was interrupted: the tuning result "
                                      "is complete, its verification is not\n"))
        elif args.verify and not args.no_figures and res.verification.get("monte_carlo"):
            from hldesign.design.plots import peak_distribution_figure
            from hldesign.design.verify import spectral_overlay
            from hldesign.plotting.style import save_figure

            f = out / f"verification_peaks.{args.figure_format}"
            pred = spectral_overlay(res.optimum, pr)
            save_figure(peak_distribution_figure(res.verification["monte_carlo"], pred), f,
                        args.dpi)
            files.append(f)
        for f in files:
            print(f"wrote {f}")
    return rc


def _codesign_and_write(args, pr, out, ex, say) -> int:
    """``--active``: the co-design (:mod:`hldesign.design.codesign`), its comparison table
    and files (``codesign.json``, ``passive/``, ``active/``)."""
    import json

    from hldesign.atomic import write_atomic
    from hldesign.design import save_result
    from hldesign.design.codesign import bandwidth_study, codesign, comparison

    res = codesign(pr, args.active, progress=say, executor=ex)
    cmp = comparison(res)
    best = res.best_candidate
    if best is not None and best["design"] is not None:
        say("co-design: actuator bandwidth and delay study")
        cmp["bandwidth"] = bandwidth_study(best["problem"], best["parameters"],
                                           best["design"])
    rc = 0 if best is not None else 1
    if args.verify:
        from hldesign.design.verify import monte_carlo

        runs = [("passive", res.passive_problem, res.passive.optimum)]
        if best is not None:
            runs.append(("active", best["problem"], best["parameters"]))
        for key, prob, params in runs:
            say(f"co-design: Monte Carlo of the {key} design")
            mc = monte_carlo(params, prob, n=args.verify_realisations, dt=args.verify_dt,
                             executor=ex, progress=say, level=args.verify_level)
            cmp[key]["monte_carlo"] = {
                "n": mc.get("n"), "dt_s": args.verify_dt, "speeds": [
                    {k: sp.get(k) for k in ("label", "crossings", "failures", "contacts",
                                            "max_ratio", "max_ratio_channel", "comfort_mean",
                                            "designer_max", "verdict")}
                    for sp in mc["speeds"]]}
            if key == "active" and mc.get("any_contact"):
                rc = 1
    print(codesign_table(cmp))
    files = [write_atomic(out / "codesign.json", json.dumps(cmp, indent=1, default=str))]
    files += save_result(res.passive, out / "passive", force=True, figures=False,
                         parameters=args.parameters)
    if best is not None and best["result"] is not None:
        files += save_result(best["result"], out / "active", force=True, figures=False,
                             parameters=args.parameters)
    for f in files:
        print(f"wrote {f}")
    return rc


def codesign_table(cmp: dict) -> str:
    """The co-design's closing table: best passive against best active."""
    lines = [f"co-design ({cmp['controller']}): candidates"]
    for c in cmp["candidates"]:
        lines.append(f"  {c['label']:52s} objective {c['objective']:.4f}"
                     + ("" if c["feasible"] else "  INFEASIBLE")
                     + ("" if c.get("actuator_ratio") is None
                        else f"  actuator peak/limit {c['actuator_ratio']:.2f}")
                     + ("" if not c.get("retune") else
                        f"  (re-tune: {c['retune']['status']}, objective "
                        f"{c['retune']['objective']:.4f}"
                        + ("" if c["retune"]["feasible"] else ", infeasible") + ")"))
    designs = [("passive", cmp["passive"])] + ([("active", cmp["active"])]
                                                if "active" in cmp else [])
    for key, d in designs:
        lines.append(f"{key}: ride {d['objective']:.4f} ({cmp.get('objective_kind')})"
                     + ("" if d["feasible"] else "  (infeasible)")
                     + (f"  [{d['label']}]" if "label" in d else ""))
        for sp in (d.get("screen") or {}).get("speeds", []):
            lines.append(f"  screen {sp['label']}: {sp['failures']} / {sp['crossings']} "
                         f"failed, worst peak/limit {sp['max_ratio']:.3f}, ride "
                         f"{sp['comfort_mean']:.4f}; " + ", ".join(
                             f"{g} {v:.2f}" for g, v in (sp["designer_max"] or {}).items()))
        for g, c in d.get("constraints", {}).items():
            lines.append(f"  {g:28s} peak {c['peak']:10.4g} of {c['limit']:10.4g}  "
                         f"margin {100 * c['margin_fraction']:+6.1f} %")
        for case, a in (d.get("actuator") or {}).items():
            lines.append(f"  actuator {case:18s} peak force {a['force_peak_N']:8.0f} N, "
                         f"peak power {a['power_peak_W']:8.0f} W, mean {a['power_mean_W']:+8.1f} W")
        cl = d["closed_loop"]
        line = f"  closed loop: slowest pole {cl['max_real_pole']:.3f} 1/s"
        if "disk" in cl:
            lo, hi = cl["gain_range"]
            line += (f", disk margin {cl['disk']:.3f} (gain {cl['gain_margin'][0]:.2f}.."
                     f"{cl['gain_margin'][1]:.2f}, phase +-{cl['phase_margin_deg']:.1f} deg), "
                     f"stable for gains {lo:.2f}..{hi:.2f}")
        lines.append(line)
        for sp in (d.get("monte_carlo") or {}).get("speeds", []):
            lines.append(f"  Monte Carlo {sp['label']}: {sp['failures']} / {sp['crossings']} "
                         f"failed, worst peak/limit {sp['max_ratio']:.3f} "
                         f"({sp['max_ratio_channel']}), ride {sp['comfort_mean']:.4f}")
    if "active" in cmp:
        lines.append(f"ride improvement over the best passive: "
                     f"{100 * cmp['improvement']:.1f} %")
    for row in cmp.get("bandwidth", []):
        lines.append(f"  actuator {row['bandwidth_hz']:4g} Hz delay {1e3 * row['delay_s']:.1f} ms:"
                     f" r.m.s. acc passive {row['passive']:.4f}, controller as designed "
                     f"{row['fixed']:.4f}, redesigned {row['redesigned']:.4f} m/s^2")
    return "\n".join(lines)


def _bounds_lines(res):
    lines = [f"{'parameter':34s} {'before':>12s} {'after':>12s}  bound active?"]
    for n in res.variables:
        act = res.active_bounds.get(n, "no")
        mult = res.bound_multipliers.get(n)
        extra = f" (dJ*/dln p = {mult:.3g})" if mult is not None and act != "no" else ""
        lines.append(f"{n:34s} {res.initial[n]:12.5g} {res.optimum[n]:12.5g}  {act}{extra}")
    return lines


#: Display unit of a constraint by its channel: (SI unit, shown unit, factor SI -> shown).
_LENGTH, _FORCE = ("m", "mm", 1e3), ("N", "kN", 1e-3)


def _constraint_unit(channel: str) -> tuple:
    """``(shown unit, factor from SI)`` of a constraint row, from its channel name: the
    ``[unit]`` the row names, else lengths (gaps, strokes, deflections) in mm and forces
    in kN, the units the limits are quoted in."""
    if channel.endswith("]") and "[" in channel:
        return channel[channel.rindex("[") + 1:-1], 1.0
    words = channel.replace("_", " ")
    if any(w in words for w in ("gap", "stroke", "deflection", "displacement")):
        return _LENGTH[1:]
    if "force" in words or "capacity" in words:  # magnet force demand against capacity
        return _FORCE[1:]
    return "", 1.0


def _constraint_lines(res, unit):
    lines = []
    for c in res.constraints:
        if c["kind"] == "path" and not c["active"]:
            continue
        shown, f = _constraint_unit(c["channel"])
        tail = "" if c["channel"].endswith("]") else f" {shown}"
        per = f"({shown})" if shown and shown != "-" else "(limit)"
        lines.append(f"  {c['case']:14s} {c['channel']:36s} {c['peak'] * f:10.4g} of "
                     f"{c['effective_limit'] * f:10.4g}{tail}  margin "
                     f"{100 * c['margin_fraction']:+7.2f} %"
                     f"  {'ACTIVE' if c['active'] else '      '}  dJ*/dlimit "
                     f"{c['d_objective_d_limit'] / f:.4g} {unit}/{per}")
    return lines


def _verification_lines(ver):
    lines = []
    mc = ver.get("monte_carlo")
    if mc:
        lines.append(f"Monte Carlo verification (level {mc.get('level', '?')}: {mc['n']} unseen "
                     f"realisations per case, dt {mc['dt_s']:g} s, full band, faded start; "
                     f"{mc.get('wall_s', float('nan')):.0f} s, "
                     f"{mc.get('crossings_per_s', float('nan')):.1f} crossings/s):")
        for sp in mc["speeds"]:
            tail = sp.get("tail")
            lines.append(f"  {sp['label']:10s} {sp.get('failures', sp['contacts']):4d} / "
                         f"{sp['crossings']} crossings failed ({sp['contacts']} contact, "
                         f"{sp.get('force_capacity_exceedances', 0)} force capacity), worst "
                         f"peak/limit {sp['max_ratio']:.3f} ({sp['max_ratio_channel']}): "
                         f"{sp.get('verdict', '')}")
            if tail:
                lines.append(f"  {'':10s} tail fit (peaks over threshold, GPD): P ~ "
                             f"{tail['p']:.2g}, 95 % CI [{tail['ci'][0]:.2g}, "
                             f"{tail['ci'][1]:.2g}] (model-based estimate, not a proof)")
        if mc.get("verdict"):
            lines.append(f"verdict: {mc['verdict']}")
    ot = ver.get("other_tracks")
    if ot:
        lim = ot["ride_limits"]
        lines.append(f"other track types (not tuned for; {ot['n']} unseen realisations each; "
                     f"ride limits: {lim['comfort_rms']} m/s^2 r.m.s., |a| <= "
                     f"{lim['acc_peak']} m/s^2, jerk <= {lim['jerk_peak']} m/s^3):")
        for sp in ot["speeds"]:
            st = ", ".join(f"{g} {v:.2f}" for g, v in sp["designer_max"].items())
            lines.append(f"  {sp['case']:24s} {sp['failures']} / {sp['crossings']} failed, worst "
                         f"peak/limit {sp['max_ratio']:.3f}; {st} of the limit; ride "
                         f"{sp['comfort_mean']:.3f} m/s^2, |a| {sp['acc_peak_max']:.2f}, jerk "
                         f"{sp['jerk_peak_max']:.2f}"
                         + ("" if sp["ride_within_limits"] else "  RIDE LIMIT EXCEEDED")
                         + ("" if sp["strokes_within_limits"] else "  STROKE EXCEEDED"))
    for key, title in (("in_sample", "tuning cases, fine RK4"),
                       ("out_of_sample_band", "unseen seeds, tuning band"),
                       ("out_of_sample", "unseen seeds, full band")):
        for c in ver.get(key, []):
            lines.append(f"  {title:26s} {c['case']:14s} dt {1e3 * c['dt_s']:.3g} ms: worst "
                         f"{c['worst_channel']} {100 * c['worst_margin_fraction']:+.2f} %"
                         + ("  BEYOND (1-margin) LIMIT" if c["contact"] else ""))
    cv = ver.get("cvodes", {})
    if cv:
        lines.append(f"  CVODES vs RK4 ({cv['case']}, {cv['distance_m']:g} m): max gap "
                     f"difference {1e3 * cv['max_gap_difference_m']:.2e} mm")
    return lines


def table(res) -> str:
    """The closing table: parameters, bounds, objective, constraints, verification."""
    from hldesign.design.channels import objective_label

    title, unit = objective_label(res.problem.get("objective", "iso2631"))
    lines = [res.message] + ([res.design_basis["text"]] if res.design_basis.get("text")
                             else []) + _bounds_lines(res)
    lines.append(f"objective ({title}): {res.objective_initial:.4f} -> "
                 f"{res.objective_optimum:.4f} {unit} "
                 f"({100 * (res.objective_optimum / res.objective_initial - 1):+.1f} %)")
    rounds = res.timing.get("rounds", [])
    lines.append(f"IPOPT: {res.status}; rounds: " + ", ".join(
        f"{r['iterations']} it ({r['status']})" for r in rounds)
        + f"; {res.timing.get('n_evaluations', 0)} crossings simulated with sensitivities, "
          f"{res.timing.get('total', float('nan')):.1f} s")
    if res.explanations:
        lines.append("what sets each design variable:")
        for e in res.explanations:
            lines.append(f"  {e['variable']:32s} {e['text']}")
    modes = res.carbody_modes or {}
    if modes.get("optimum"):
        ini = {m["dof"]: m for m in modes.get("initial", [])}
        lines.append("car-body modes (linearised model): initial -> optimum")
        for m in modes["optimum"]:
            i = ini.get(m["dof"])
            before = f"{i['frequency_hz']:.3f} Hz zeta {i['damping_ratio']:.3f} -> " if i else ""
            lines.append(f"  {m['dof']:20s} {before}{m['frequency_hz']:.3f} Hz zeta "
                         f"{m['damping_ratio']:.3f}")
        lines.append("  damping set by: " + ("; ".join(modes["set_by"]) if modes.get("set_by")
                                             else "no active modal limit (the ride objective "
                                             "and the clearance constraints)"))
    lines += list(res.warnings)
    lines.append(f"constraints (value of limit; {len(res.active_constraints)} active):")
    lines += _constraint_lines(res, unit)
    for k, v in res.limit_multipliers.items():
        lines.append(f"  {k} clearance: dJ*/dL = {v:.4g} ({unit})/mm")
    if res.verification:
        lines += _verification_lines(res.verification)
    return "\n".join(lines)
