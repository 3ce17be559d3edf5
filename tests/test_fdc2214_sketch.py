"""The reference Arduino sketch in docs/fdc2214-bridge.md compiles (avr-g++, Arduino AVR core).

Compile-only: the translation unit of the sketch, with the core's and Wire's headers, for an
ATmega328P (Uno, USB-UART) and an ATmega32U4 (Leonardo, native USB: ``Serial`` is ``Serial_``).
Skips without Debian's gcc-avr / avr-libc / arduino-core-avr (``.ci/run`` installs them).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from app.devices.fdc2214.protocol import is_banner, parse_banner, parse_line

DOC = Path(__file__).resolve().parents[1] / "docs" / "fdc2214-bridge.md"
CORE = Path("/usr/share/arduino/hardware/arduino/avr")
TARGETS = {
    "uno": ("atmega328p", "standard", ["-DARDUINO_AVR_UNO"]),
    "leonardo": (
        "atmega32u4",
        "leonardo",
        ["-DARDUINO_AVR_LEONARDO", "-DUSB_VID=0x2341", "-DUSB_PID=0x8036"],
    ),
}


def sketch_source() -> str:
    """The sketch: the one ``cpp`` block of the document."""
    blocks = re.findall(r"```cpp\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1, "docs/fdc2214-bridge.md should hold exactly one cpp block"
    return blocks[0]


def test_the_sketch_speaks_protocol_v1() -> None:
    """What the sketch prints is what the reader parses: the banner, and a line formatted with
    the sketch's own format strings and XOR checksum."""
    src = sketch_source()
    assert "PERIOD_US = 4000" in src  # 250 Hz
    banner = "".join(re.findall(r'Serial\.print\(F\("(# fdc2214-bridge[^"]*)"\)\)', src))
    assert is_banner(banner.encode())
    assert parse_banner(banner + "20000000 fin_sel=2 rcount=4500 ch=0")["rate_hz"] == "250"
    (body_fmt,) = re.findall(r'snprintf\(line, sizeof\(line\), "([^"]+)"', src)
    (tail_fmt,) = re.findall(r'snprintf\(line \+ n, sizeof\(line\) - n, "([^"]+)"', src)
    t_us, raw, status = 4_000_000_123, 146_000_123, 0x24
    body = body_fmt.replace("%lu", "{}").replace("%X", "{:X}").format(t_us, raw, status)
    cs = 0
    for ch in body.encode():
        cs ^= ch
    line = body + tail_fmt.replace("%02X", f"{cs:02X}").replace("\\n", "\n")
    sample = parse_line(line.encode(), require_checksum=True)
    assert (sample.t_us, sample.raw, int(sample.status)) == (t_us, raw, status)


@pytest.mark.parametrize("board", sorted(TARGETS))
def test_the_sketch_compiles_warning_free(board: str, tmp_path: Path) -> None:
    compiler = shutil.which("avr-g++")
    if compiler is None or not (CORE / "cores" / "arduino" / "Arduino.h").is_file():
        pytest.skip("gcc-avr / arduino-core-avr not installed (.ci/run installs them)")
    mcu, variant, defines = TARGETS[board]
    src = tmp_path / "fdc2214_bridge.cpp"
    src.write_text(sketch_source(), encoding="utf-8")
    obj = tmp_path / "fdc2214_bridge.o"
    cmd = [
        compiler, "-c", "-Os", "-Wall", "-Wextra", "-std=gnu++11", "-fno-exceptions",
        f"-mmcu={mcu}", "-DF_CPU=16000000L", "-DARDUINO=10807", "-DARDUINO_ARCH_AVR", *defines,
        f"-I{CORE / 'cores' / 'arduino'}", f"-I{CORE / 'variants' / variant}",
        f"-I{CORE / 'libraries' / 'Wire' / 'src'}",
        "-x", "c++", "-include", "Arduino.h", str(src), "-o", str(obj),
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    ours = [line for line in done.stderr.splitlines() if "fdc2214_bridge.cpp" in line]
    assert ours == [], "\n".join(ours)  # no warning in the sketch itself
    assert obj.stat().st_size > 0
