"""Prophesee sensors a RAW header can name, and their sizes.

Older RAW files (Metavision before 4.0, such as the sparklers sample) state no ``geometry``
and no ``format`` size; they name the camera only through ``% plugin_name`` (the HAL plugin
that recorded them), ``% system_ID``, ``% sensor_generation`` or ``% sensor_name``. This
module maps those names to the sensor's size, the way OpenEB's HAL does when it opens such a
file (``hal_psee_plugins``: the plugin list of its ``CMakeLists.txt``, the system IDs of
``devices/utils/device_system_id.h``, and its device-discovery tests, which open a header
holding only ``system_ID`` and expect ``VGAGeometry`` 640x480 for Gen3.0/Gen3.1 and
``HDGeometry`` 1280x720 for Gen4.0/Gen4.1). The same table is printed in ``docs/formats.md``.

A name missing from the table gives no size: the importer then asks for ``--width/--height``
rather than guess. Values that name several sensors of different sizes are left out on
purpose: ``sensor_generation 4.2`` is IMX636 and IMX646 (1280x720) but also IMX637 and IMX647
(smaller), and the universal plugin ``hal_plugin_prophesee`` records every sensor.

Examples
--------
>>> sensor_from_header({"plugin_name": "hal_plugin_gen3_fx3", "system_ID": "21"})
(Sensor(name='Prophesee Gen3.0 VGA', width=640, height=480), 'plugin_name hal_plugin_gen3_fx3')
>>> sensor_from_header({"plugin_name": "hal_plugin_prophesee"}) is None
True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Sensor:
    """A sensor family and its pixel array.

    Attributes
    ----------
    name : str
        What it is called in messages and in ``extra["size_from"]``.
    width, height : int
        Pixels.
    """

    name: str
    width: int
    height: int


GEN30 = Sensor("Prophesee Gen3.0 VGA", 640, 480)
GEN31 = Sensor("Prophesee Gen3.1 VGA", 640, 480)
GEN40 = Sensor("Prophesee Gen4.0 HD", 1280, 720)
GEN41 = Sensor("Prophesee Gen4.1 HD", 1280, 720)
IMX636 = Sensor("Sony/Prophesee IMX636 HD", 1280, 720)
IMX646 = Sensor("Sony/Prophesee IMX646 HD", 1280, 720)
GENX320 = Sensor("Prophesee GenX320", 320, 320)

PLUGINS: dict[str, Sensor] = {
    "hal_plugin_gen3_fx3": GEN30,
    "hal_plugin_gen31_fx3": GEN31,
    "hal_plugin_gen31_evk2": GEN31,
    "hal_plugin_gen31_evk3": GEN31,
    "hal_plugin_gen4_fx3": GEN40,
    "hal_plugin_gen4_evk2": GEN40,
    "hal_plugin_gen41_evk2": GEN41,
    "hal_plugin_gen41_evk3": GEN41,
    "hal_plugin_imx636_evk2": IMX636,
    "hal_plugin_imx636_evk3": IMX636,
    "hal_plugin_imx636_evk4": IMX636,
}
"""``% plugin_name``: OpenEB's Prophesee HAL plugins, one per camera family."""

SYSTEM_IDS: dict[int, Sensor] = {
    0x15: GEN30, 0x17: GEN30, 0x97: GEN30, 0x19: GEN30, 0x99: GEN30, 0x1D: GEN30,
    0x21: GEN30, 0xA1: GEN30,
    0x1C: GEN31, 0x22: GEN31, 0xA2: GEN31, 0x23: GEN31, 0x28: GEN31, 0x29: GEN31,
    0x1A: GEN40, 0x1F: GEN40,
    0x27: GEN41, 0x30: GEN41,
    0x31: IMX636, 0x32: IMX636, 0x3A: IMX636,
    0x35: IMX646,
    0x40: GENX320,
}
"""``% system_ID`` (decimal in the header): OpenEB's ``SystemId`` values whose sensor it
knows (``systemid2version``); e.g. the sparklers file's ``21`` is ``SYSTEM_CCAM3_GEN3``."""

GENERATIONS: dict[str, Sensor] = {
    "3.0": GEN30, "3": GEN30, "3.1": GEN31, "4.0": GEN40, "4": GEN40, "4.1": GEN41,
    "320": GENX320, "320.0": GENX320,
}
"""``% sensor_generation`` (``major.minor`` of ``systemid2version``); 4.2 is ambiguous."""

SENSOR_NAMES: dict[str, Sensor] = {
    "gen3.0": GEN30, "gen3.1": GEN31, "gen4.0": GEN40, "gen4.1": GEN41, "imx636": IMX636,
    "imx646": IMX646, "genx320": GENX320,
}
"""``% sensor_name``, lower-cased (the names ``I_HW_Identification`` reports)."""

GEN3_EM_SUBSYSTEMS = (0x0503, 0x0403)
"""``% subsystem_ID`` values (low 16 bits) of Gen3 ATIS cameras with exposure measurement,
whose array is HVGA, not VGA (OpenEB ``EM_SUBSYSTEM_IDS``): such a Gen3 header gives no size."""


def sensor_from_header(fields: Mapping[str, str]) -> tuple[Sensor, str] | None:
    """The sensor a RAW header names, and the header line that says so.

    Parameters
    ----------
    fields : mapping of str to str
        The ``% key value`` lines of the header.

    Returns
    -------
    (Sensor, str) or None
        The sensor and ``"key value"`` of the line it came from, tried in the order
        ``plugin_name``, ``sensor_name``, ``system_ID``, ``sensor_generation``; None when no
        line names a sensor of known size.
    """
    found = _lookup(fields)
    if found is None:
        return None
    sensor, line = found
    if sensor in (GEN30, GEN31) and _is_gen3_em(fields.get("subsystem_ID", "")):
        return None  # an ATIS HVGA camera behind the same plugin and system IDs
    return sensor, line


def _lookup(fields: Mapping[str, str]) -> tuple[Sensor, str] | None:
    plugin = fields.get("plugin_name", "").strip()
    if plugin in PLUGINS:
        return PLUGINS[plugin], f"plugin_name {plugin}"
    name = fields.get("sensor_name", "").strip()
    if name.lower() in SENSOR_NAMES:
        return SENSOR_NAMES[name.lower()], f"sensor_name {name}"
    system = fields.get("system_ID", "").strip()
    if system.isdigit() and int(system) in SYSTEM_IDS:
        return SYSTEM_IDS[int(system)], f"system_ID {system}"
    generation = fields.get("sensor_generation", "").strip()
    if generation in GENERATIONS:
        return GENERATIONS[generation], f"sensor_generation {generation}"
    return None


def _is_gen3_em(value: str) -> bool:
    value = value.strip()
    try:
        number = int(value, 0) if value.lower().startswith("0x") else int(value)
    except ValueError:
        return False
    return (number & 0xFFFF) in GEN3_EM_SUBSYSTEMS
