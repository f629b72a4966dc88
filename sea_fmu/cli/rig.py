"""``sea-fmu rig``: serve the SeaPlant model as a virtual HIL rig.

A typer command function; :mod:`sea_fmu.cli.app` registers it (``app.command()(rig)``).
Like the rest of the CLI it only prints and picks exit codes: 0 when it stopped
(Ctrl-C or SIGTERM, ``--sessions N`` sessions ended, or ``--wait`` seconds without
a session), 2 on bad options
(including a non-loopback ``--host`` without ``--key-file``, or an unusable key file).

The plant need not be the model: ``--params FILE`` (a parameter file, e.g. from
``sea-fmu identify``), then ``--set NAME=VALUE`` (any SeaPlant parameter, SI units),
then ``--delay`` (the input delay ``T_d``), ``--fig9-noise`` and the other plant
options apply in that order; naming one parameter both in ``--set`` and in its own
option is refused.

It serves one session after another (a scenario's variants, one bridge each), each
from rest, and prints one line as each ends; ``--sessions N`` exits after N.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import fail
from sea_fmu.core.waiting import ignored_from_start

__all__ = ["rig"]

_OPTION_OF = {"load_mode": "--load-mode", "noise_variance": "--noise-variance",
              "seed": "--seed", "T_d": "--delay"}


def _rig_plant(items: list[str], params: Path | None, options: dict, fig9_noise: bool):
    """The rig's plant: the file, then --set, then the options (one name given once)."""
    from sea_fmu.core.errors import ParameterError
    from sea_fmu.core.params import load_param_file
    from sea_fmu.hil.rig import FIG9_NOISE_VARIANCE, rig_plant

    values: dict = dict(load_param_file(params)) if params is not None else {}
    given: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(item, "--set expects NAME=VALUE")
        if name in given:
            raise ParameterError(name, f"given twice in --set ({given[name]!r} and {value!r})")
        given[name] = value
    if fig9_noise:
        if options["noise_variance"] is not None:
            raise ParameterError("noise_variance", "--fig9-noise and --noise-variance: "
                                 "give one")
        options = {**options, "noise_variance": FIG9_NOISE_VARIANCE}
    for name, value in options.items():
        if value is not None and name in given:
            option = "--fig9-noise" if fig9_noise and name == "noise_variance" else \
                _OPTION_OF[name]
            raise ParameterError(name, f"given both by --set and by {option}: give one")
    values.update(given)
    values.update({k: v for k, v in options.items() if v is not None})
    return rig_plant(values)


def _plant_line(built) -> None:
    changed = built.differences()
    typer.echo("plant: " + (", ".join(f"{k}={v:g}" for k, v in changed.items())
                            + " (the rest as SeaPlant's defaults, paper Table 1)"
                            if changed else "SeaPlant's defaults (paper Table 1)"))


def _run_native(command: list[str]) -> int:
    """Run the C rig (it prints its own lines); pass Ctrl-C or SIGTERM on; its exit code.

    The handlers are set before the rig starts: a signal that arrives while ``Popen``
    is still starting it (the rig may already be listening) is held and passed on once
    the rig's process is known, instead of interrupting ``Popen`` and leaving the rig
    running with nobody to stop it. A signal ignored from the start stays ignored (the
    rig inherits that too).
    """
    import subprocess
    import sys

    proc: subprocess.Popen | None = None
    held: list[int] = []

    def forward(signum, frame):
        if proc is None:
            held.append(signum)
        else:
            proc.send_signal(signum)

    previous = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)
                if not ignored_from_start(sig)}
    try:
        sys.stdout.flush()
        proc = subprocess.Popen(command)
        for signum in held:
            proc.send_signal(signum)
        return proc.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def rig(
    port: Annotated[int, typer.Option("--port", "-p", help="UDP port (0: pick a free one).")]
    = 50007,
    host: Annotated[str, typer.Option(
        help="Address to bind: loopback, or any address with --key-file.")] = "127.0.0.1",
    key_file: Annotated[Path | None, typer.Option(
        "--key-file", help="Pre-shared key file (>= 16 bytes, not accessible by other "
        "users): every datagram is authenticated (HMAC-SHA256). Give the bridge FMU the "
        "same file (parameter key_file).")] = None,
    realtime: Annotated[bool, typer.Option(
        "--realtime/--fast", help="Send each reply at its wall-clock instant t + h, "
        "or as soon as computed.")] = True,
    timeout: Annotated[float, typer.Option(
        help="Watchdog, in seconds: without a new request for this long (controller "
        "silent, or one request still being computed) the rig stops safely "
        "(omega_d = 0).")] = 1.0,
    wait: Annotated[float | None, typer.Option(
        help="Exit after this many seconds without a session (at the start, and after "
        "each session; default: wait).")] = None,
    sessions: Annotated[int | None, typer.Option(
        "--sessions", min=1, metavar="N", help="Exit after N sessions (default: serve "
        "one after another until stopped).")] = None,
    load_mode: Annotated[int | None, typer.Option(
        help="Plant load mode: 0 fixed, 1 prescribed (phi_L_in), 2 free (tau_h) "
             "(default 0).", show_default=False)] = None,
    noise_variance: Annotated[float | None, typer.Option(
        help="Variance of the sensor noise on tau_L_meas, in N.m^2 (default 0).",
        show_default=False)] = None,
    seed: Annotated[int | None, typer.Option(
        help="Seed of the sensor noise (default 0).", show_default=False)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="NAME=VALUE",
        help="A SeaPlant parameter of the rig (repeatable; SI units, the FMU's names: "
             "J_A, b_f, K_s, K_pv, K_iv, T_d, omega_max, J_L, ...).")] = None,
    params: Annotated[Path | None, typer.Option(
        "--params", metavar="FILE",
        help="Parameter file (sea-fmu-params JSON, e.g. from sea-fmu identify) with the "
             "rig's plant parameters; --set and the options below override it.")] = None,
    delay: Annotated[float | None, typer.Option(
        "--delay", metavar="SECONDS",
        help="Input delay T_d of the servo on omega_d, in seconds (the plant parameter T_d). "
             "Not --reply-delay.")] = None,
    fig9_noise: Annotated[bool, typer.Option(
        "--fig9-noise", help="The sensor noise of the paper's Fig. 9 (noise_variance = "
        "0.01 N.m^2 on tau_L_meas).")] = False,
    reply_delay: Annotated[float, typer.Option(
        "--reply-delay", metavar="SECONDS", help="Test mode: send every "
        "--reply-delay-every-th reply this many seconds late.")] = 0.0,
    reply_delay_every: Annotated[int, typer.Option(
        "--reply-delay-every", metavar="N", help="Test mode: which replies --reply-delay "
        "delays (0: none).")] = 0,
    native: Annotated[bool, typer.Option(
        "--native", help="Serve the native C plant with the C rig library (sea_fmu/hil/c, "
        "compiled at first use; POSIX), the reference of a firmware port.")] = False,
):
    """Serve the SEA plant model as a rig for the SeaPlantBridge FMU (UDP, protocol v2)."""
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.hil.protocol import load_key
    from sea_fmu.hil.rig import VirtualRig

    options = {"load_mode": load_mode, "noise_variance": noise_variance, "seed": seed,
               "T_d": delay}
    try:
        key = None if key_file is None else load_key(key_file)
        built = _rig_plant(set_ or [], params, options, fig9_noise)
        if native:
            from sea_fmu.hil.native_rig import rig_command

            command = rig_command(built, host=host, port=port, key_file=key_file, key=key,
                                  realtime=realtime, timeout=timeout, wait=wait,
                                  reply_delay=reply_delay, reply_delay_every=reply_delay_every,
                                  sessions=sessions)
        else:
            server = VirtualRig(built.plant, host=host, port=port, realtime=realtime,
                                timeout=timeout, wait=wait, key=key,
                                initial=(built.phi_A0, built.phi_L0),
                                reply_delay=reply_delay, reply_delay_every=reply_delay_every,
                                sessions=sessions, on_session_end=_session_line)
    except (SeaFmuError, OSError) as exc:
        fail(str(exc))
    if native:
        _plant_line(built)
        raise typer.Exit(_run_native(command))
    address = f"{server.address[0]}:{server.port}"
    _plant_line(built)
    typer.echo(f"virtual rig listening on udp://{address} "
               f"({'real time' if realtime else 'as fast as possible'}, "
               f"{'HMAC key' if key else 'no key'}, "
               f"safe stop after {timeout:g} s without a request); Ctrl-C to stop")
    try:
        report = server.serve()
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (raised alike by the CLI)
        server.stop()
        report = server.report
        name = signal.Signals(getattr(exc, "signum", signal.SIGINT)).name
        report.reason = report.reason or f"interrupted ({name})"
    finally:
        server.close()
    done = server.finished
    steps = sum(r.steps for r in done)
    why = f"--sessions {sessions} served" if report in done and sessions is not None \
        and len(done) >= sessions else (report.reason or "done")
    typer.echo(f"rig stopped: {why}; {len(done)} session"
               f"{'s' if len(done) != 1 else ''}, {steps} steps; command held at "
               f"omega_d = {server.command:g} rad/s")
    if report not in done and report.rejected:
        _dropped_line(report)


def _session_line(report, number: int) -> None:
    """The line printed when session ``number`` ends (VirtualRig.on_session_end)."""
    peer = f"{report.peer[0]}:{report.peer[1]}" if report.peer else "-"
    typer.echo(f"session {number} (controller {peer}) ended: {report.reason or 'done'}; "
               f"{report.steps} steps, {report.requests} requests, {report.replays} "
               f"replays, {report.time_gaps} time gaps, {report.overruns} late replies, "
               f"{report.bad_input} refused steps")
    if report.rejected:
        _dropped_line(report)


def _dropped_line(report) -> None:
    typer.echo(f"dropped {report.rejected} datagrams: {report.foreign} from another "
               f"peer ({report.refused_hellos} HELLO), {report.wrong_session} with a "
               f"wrong session id, {report.out_of_window} out of the sequence window, "
               f"{report.bad_tag} unauthenticated, {report.bad} malformed, "
               f"{report.errors} that raised; first: {report.log[0] if report.log else '-'}")
