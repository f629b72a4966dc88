"""``sea-fmu rig``: serve the SeaPlant model as a virtual HIL rig.

A typer command function; :mod:`sea_fmu.cli.app` registers it (``app.command()(rig)``).
Like the rest of the CLI it only prints and picks exit codes: 0 after a session
ended (the controller went silent or sent STOP, or Ctrl-C), 2 on bad options
(including a non-loopback ``--host`` without ``--key-file``, or an unusable key file).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated

import typer

from sea_fmu.cli.errors import fail

__all__ = ["rig"]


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
        help="Give up after this many seconds without a first request (default: "
        "wait).")] = None,
    load_mode: Annotated[int, typer.Option(
        help="Plant load mode: 0 fixed, 1 prescribed (phi_L_in), 2 free (tau_h).")] = 0,
    noise_variance: Annotated[float, typer.Option(
        help="Variance of the sensor noise on tau_L_meas [N.m^2].")] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the sensor noise.")] = 0,
):
    """Serve the SEA plant model as a rig for the SeaPlantBridge FMU (UDP, protocol v2)."""
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.core.plant import SeaPlantModel
    from sea_fmu.hil.protocol import load_key
    from sea_fmu.hil.rig import VirtualRig

    try:
        key = None if key_file is None else load_key(key_file)
        plant = SeaPlantModel(load_mode=load_mode, noise_variance=noise_variance, seed=seed)
        server = VirtualRig(plant, host=host, port=port, realtime=realtime, timeout=timeout,
                            wait=wait, key=key)
    except (SeaFmuError, OSError) as exc:
        fail(str(exc))
    address = f"{server.address[0]}:{server.port}"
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
    typer.echo(f"rig stopped: {report.reason or 'done'}; {report.steps} steps, "
               f"{report.requests} requests, {report.overruns} late replies, "
               f"{report.bad_input} refused steps; command held at omega_d = "
               f"{server.command:g} rad/s")
    if report.rejected:
        typer.echo(f"dropped {report.rejected} datagrams: {report.foreign} from another "
                   f"peer ({report.refused_hellos} HELLO), {report.wrong_session} with a "
                   f"wrong session id, {report.out_of_window} out of the sequence window, "
                   f"{report.bad_tag} unauthenticated, {report.bad} malformed, "
                   f"{report.errors} that raised; first: {report.log[0] if report.log else '-'}")
