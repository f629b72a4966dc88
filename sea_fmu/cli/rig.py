"""``sea-fmu rig``: serve the SeaPlant model as a virtual HIL rig on loopback.

A typer command function; :mod:`sea_fmu.cli.app` registers it (``app.command()(rig)``).
Like the rest of the CLI it only prints and picks exit codes: 0 after a session
ended (the controller went silent or sent STOP, or Ctrl-C), 2 on bad options.
"""

from __future__ import annotations

from typing import Annotated

import typer

__all__ = ["rig"]


def rig(
    port: Annotated[int, typer.Option("--port", "-p", help="UDP port (0: pick a free one).")]
    = 50007,
    host: Annotated[str, typer.Option(help="Loopback address to bind (127.0.0.1 only).")]
    = "127.0.0.1",
    realtime: Annotated[bool, typer.Option(
        "--realtime/--fast", help="Send each reply at its wall-clock instant t + h, "
        "or as soon as computed.")] = True,
    timeout: Annotated[float, typer.Option(
        help="Controller silence [s] after which the rig stops safely (omega_d = 0).")] = 1.0,
    wait: Annotated[float | None, typer.Option(
        help="Give up after this long [s] without a first request (default: wait).")] = None,
    load_mode: Annotated[int, typer.Option(
        help="Plant load mode: 0 fixed, 1 prescribed (phi_L_in), 2 free (tau_h).")] = 0,
    noise_variance: Annotated[float, typer.Option(
        help="Variance of the sensor noise on tau_L_meas [N.m^2].")] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the sensor noise.")] = 0,
):
    """Serve the SEA plant model as a rig for the SeaPlantBridge FMU (UDP, loopback)."""
    from sea_fmu.core.errors import SeaFmuError
    from sea_fmu.core.plant import SeaPlantModel
    from sea_fmu.hil.rig import VirtualRig

    try:
        plant = SeaPlantModel(load_mode=load_mode, noise_variance=noise_variance, seed=seed)
        server = VirtualRig(plant, host=host, port=port, realtime=realtime, timeout=timeout,
                            wait=wait)
    except (SeaFmuError, OSError) as exc:
        typer.echo(f"sea-fmu: {exc}", err=True)
        raise typer.Exit(2) from None
    address = f"{server.address[0]}:{server.port}"
    typer.echo(f"virtual rig listening on udp://{address} "
               f"({'real time' if realtime else 'as fast as possible'}, "
               f"safe stop after {timeout:g} s of silence); Ctrl-C to stop")
    try:
        report = server.serve()
    except KeyboardInterrupt:
        server.stop()
        report = server.report
        report.reason = report.reason or "interrupted (Ctrl-C)"
    finally:
        server.close()
    typer.echo(f"rig stopped: {report.reason or 'done'}; {report.steps} steps, "
               f"{report.requests} requests, {report.overruns} late replies, "
               f"{report.bad} bad datagrams; command held at omega_d = {server.command:g} rad/s")
