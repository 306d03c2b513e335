"""Generated controller firmware on emulated microcontrollers: built, run, measured.

The toolchain is Debian's: ``arm-none-eabi-gcc`` with newlib's semihosting library (librdimon) and
``qemu-system-arm`` (``make tools`` installs them). The targets are a Cortex-M4F (QEMU ``mps2-an386``, hard
float) and Cortex-M0+ code (QEMU ``microbit``, soft float), :data:`~.toolchain.TARGETS`.

- :mod:`.toolchain`: the targets, cross-compiling C, linking firmware around the package's start-up code and
  linker script (templates), code size and GCC's stack usage;
- :mod:`.qemu`: running firmware with semihosting, optionally logging every executed instruction;
- :mod:`.trace`: the calls of a function cut from that log, their cycle estimate and stack depth;
- :mod:`.replay`: the generated knee controller replayed on the targets and the host, bit for bit against
  the Python controller, and measured (``scripts/embedded_report.py``, ``tests/test_embedded.py``).

Any firmware is the caller's objects and :func:`~.toolchain.link_firmware`; a driver prints through
semihosting and ends with ``exit``.
"""
