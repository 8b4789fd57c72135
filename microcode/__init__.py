"""Per-fragment microcode of the Double Z Item Buffer unit: ISA (isa.toml), assembler, programs/*.mc."""
from microcode.assembler import Program, assemble, load_program, builtin_program, BUILTIN_PROGRAMS  # noqa: F401
