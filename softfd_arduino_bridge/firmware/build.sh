#!/usr/bin/env bash
# Build the softfd_bridge sketch for the Uno (ATmega328P, 16 MHz) with Debian's avr-gcc and Arduino
# core (no IDE, no Java), and the simavr harness that runs it with its UART on a pty.
#   firmware/build.sh OUTDIR   ->  OUTDIR/softfd_bridge.elf, OUTDIR/softfd_bridge.hex, OUTDIR/harness
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="$(mkdir -p "${1:?usage: build.sh OUTDIR}" && cd "$1" && pwd)"
core=/usr/share/arduino/hardware/arduino/avr/cores/arduino
variant=/usr/share/arduino/hardware/arduino/avr/variants/standard
for tool in avr-gcc avr-g++ avr-objcopy gcc pkg-config; do
  command -v "$tool" >/dev/null || { echo "build.sh: $tool missing (apt-packages.txt)" >&2; exit 2; }
done
[[ -d "$core" ]] || { echo "build.sh: Arduino core missing at $core (arduino-core-avr)" >&2; exit 2; }
mcu=(-mmcu=atmega328p -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR)
cflags=(-Os -g -ffunction-sections -fdata-sections -flto -w "${mcu[@]}" -I"$core" -I"$variant")
# DECIMAL_DIG: WString.cpp needs it with gcc-avr 5.4 (../shared/ENVIRONMENT.md)
cxxflags=("${cflags[@]}" -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -DDECIMAL_DIG=__DECIMAL_DIG__)
obj="$out/obj"; mkdir -p "$obj"
objects=()
for src in "$core"/*.c; do avr-gcc "${cflags[@]}" -c "$src" -o "$obj/$(basename "$src").o"; objects+=("$obj/$(basename "$src").o"); done
for src in "$core"/*.cpp; do avr-g++ "${cxxflags[@]}" -c "$src" -o "$obj/$(basename "$src").o"; objects+=("$obj/$(basename "$src").o"); done
for src in "$core"/*.S; do avr-gcc "${mcu[@]}" -x assembler-with-cpp -c "$src" -o "$obj/$(basename "$src").o"; objects+=("$obj/$(basename "$src").o"); done
{ echo '#include <Arduino.h>'; echo "#line 1 \"softfd_bridge.ino\""; cat "$here/softfd_bridge/softfd_bridge.ino"; } > "$obj/sketch.cpp"
avr-g++ "${cxxflags[@]}" -I"$here/softfd_bridge" -c "$obj/sketch.cpp" -o "$obj/sketch.o"
avr-gcc -Os -flto -fuse-linker-plugin -Wl,--gc-sections "${mcu[@]}" -o "$out/softfd_bridge.elf" "$obj/sketch.o" "${objects[@]}" -lm
avr-objcopy -O ihex -R .eeprom "$out/softfd_bridge.elf" "$out/softfd_bridge.hex"
gcc -O2 -Wall -o "$out/harness" "$here/sim/harness.c" $(pkg-config --cflags --libs simavr simavrparts) -lelf -lpthread
echo "built $out/softfd_bridge.elf ($(avr-size -A "$out/softfd_bridge.elf" | awk '/^.text/ {print $2}') bytes of flash) and $out/harness"
