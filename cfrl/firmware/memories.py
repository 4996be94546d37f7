"""The memories a simulated CF2.1 registers, in the firmware's registration order.

``memoryRegisterHandler`` numbers memories as the subsystems register them during start-up
(``system.c``): the I2C EEPROM (``configblockInit``), the trajectory memory
(``commanderInit`` → high-level commander), the memory tester (``memInit``), then
``deckInit``: the 1-wire memory of each attached deck, the deck memory, the deck-controller
DFU memory, and the deck drivers' own (the Lighthouse deck's geometry/calibration memory).
"""

from __future__ import annotations

from collections.abc import Callable

from cfrl.firmware.cvalues import CType
from cfrl.firmware.eeprom import Eeprom
from cfrl.firmware.mem_decks import (
    DECKS,
    DeckCtrlDfuMemory,
    DeckMemory,
    LighthouseMemory,
    OwMemory,
    TesterMemory,
)
from cfrl.firmware.mem_eeprom import EepromMemory
from cfrl.firmware.memory import MemoryHandler, MemoryService
from cfrl.firmware.pptraj import TrajectoryMemory


def build_memories(deck: str, eeprom: Eeprom, ctype_of: Callable[[str], CType | None],
                   traj_memory: TrajectoryMemory) -> MemoryService:
    """The memory service of a drone with ``deck`` (flow, lighthouse or none) attached."""
    decks = [DECKS[deck]] if deck in DECKS else []
    config = EepromMemory(eeprom, ctype_of)
    # configblockInit checks (and rewrites) the stored config block as it registers the memory;
    # a failed write leaves the stored block served as it is, as the EEPROM would hold it
    config.power_on()
    handlers: list[MemoryHandler] = [config, traj_memory, TesterMemory()]
    handlers += [OwMemory(d, i) for i, d in enumerate(decks)]
    handlers += [DeckMemory(decks), DeckCtrlDfuMemory()]
    if deck == "lighthouse":
        handlers.append(LighthouseMemory())
    return MemoryService(handlers)
