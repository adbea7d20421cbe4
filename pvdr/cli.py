"""The ``pvdr`` command line: the controller service's commands (:mod:`api.cli`) and, where the simulator
is installed, the simulator's (:mod:`pvdr.simulator_commands`).

The controller installs without the simulator (``pip install pvdr``, the controller image); the
simulator's commands then answer with what to install instead of a stack trace.
"""

from __future__ import annotations

from typing import Annotated

import typer

from api.cli import register as register_service_commands

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="pvdr: PV hosting capacity with demand response.",
    rich_markup_mode=None,  # help texts carry units in brackets ([kW]), not rich markup
)

SIMULATOR_COMMANDS = ("feeder-report", "simulate", "demo", "reproduce", "hosting-capacity")
# Top-level modules that only the simulator needs: plant_sim itself and the `sim` extra's packages.
SIMULATOR_MODULES = frozenset(
    {"plant_sim", "pandas", "pyarrow", "power_grid_model", "matplotlib", "tqdm", "pvlib"}
)


@app.callback()
def main() -> None:
    """pvdr: PV hosting capacity in LV feeders with electric-water-heater demand response."""


def _register_missing_simulator(missing: str) -> None:
    """Simulator commands that exit 2 naming what is missing and the extra that brings it."""

    def absent(
        ctx: typer.Context, args: Annotated[list[str] | None, typer.Argument(hidden=True)] = None
    ) -> None:
        typer.secho(
            f"error: `pvdr {ctx.info_name}` needs the simulator, which is not installed here (no module "
            f"{missing!r}): pip install 'pvdr[sim]'",
            fg=typer.colors.RED,
            err=True,
        )
        raise typer.Exit(2)

    for name in SIMULATOR_COMMANDS:
        app.command(
            name,
            help="Not installed here: needs pip install 'pvdr[sim]'.",
            context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
            add_help_option=False,
        )(absent)


def _register_simulator() -> None:
    try:
        from pvdr import simulator_commands
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] not in SIMULATOR_MODULES:
            raise
        _register_missing_simulator(exc.name or "plant_sim")
    else:
        simulator_commands.register(app)


_register_simulator()
register_service_commands(app)
