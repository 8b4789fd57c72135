"""Assembler and loader for per-fragment micro-programs.

A program is text: one micro-instruction word per line; ops on a line separated by ';'
issue together; '#' starts a comment.  Directives: `.name NAME`,
`.order front_to_back|back_to_front`.

The assembled `Program` carries both what the simulator executes (`code`, an int32 array
interpreted by `microcode.execute`) and what the timing models read (`words`, the ops per
micro-instruction word with their ISA costs).
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from microcode.errors import UserError
from microcode.textfile import read_text

HERE = Path(__file__).resolve().parent
PROGRAM_DIR = HERE / "programs"
BUILTIN_PROGRAMS = {
    "classic": "classic.mc",
    "double_z_front_to_back": "double_z_ftb.mc",
    "double_z_back_to_front": "double_z_btf.mc",
}

# Register file: z, zb, pz are depth registers; c0..c7 condition bits.
DEPTH_REGS = {"z": 0, "zb": 1, "pz": 2}
COND_REGS = {f"c{i}": i for i in range(8)}
MAX_WORDS = 256                     # micro-instruction words of one fragment program (the built-ins have 3-4)
MAX_OPS_PER_WORD = 32               # ops in one word (the built-ins have at most 3)
OPCODES = {name: n for n, name in enumerate(
    ["rdz", "rdp", "clt", "cgt", "cle", "cge", "ceq", "and", "or", "not", "wrz", "wri", "mod", "step"])}
# Operand signatures: d = depth register, c = condition register.
SIGNATURE = {
    "rdz": ("zb",), "rdp": ("pz",),
    "clt": "cdd", "cgt": "cdd", "cle": "cdd", "cge": "cdd", "ceq": "cdd",
    "and": "ccc", "or": "ccc", "not": "cc",
    "wrz": "c", "wri": "c", "mod": "c", "step": "",
}


class ProgramError(UserError):
    """An assembly error; the message names the file and line."""


@dataclass(frozen=True)
class Op:
    name: str
    operands: tuple[str, ...]
    kind: str
    cycles: int
    delay: str
    traffic: str
    resource: str

    def reads(self) -> tuple[str, ...]:
        if self.kind in ("compare", "logic"):
            return self.operands[1:]
        if self.kind == "write":
            return self.operands
        return ()

    def writes(self) -> tuple[str, ...]:
        if self.kind in ("compare", "logic", "memory_read"):
            return self.operands[:1]
        return ()


@dataclass(frozen=True)
class Program:
    """An assembled micro-program: `words[w]` are the ops issued together in word w."""

    name: str
    order: str                          # front_to_back | back_to_front
    words: tuple[tuple[Op, ...], ...]
    code: np.ndarray                    # (n_ops, 4) int32: opcode, dst, src1, src2 (-1 = none)
    source: str

    @property
    def reads_previous_z(self) -> bool:
        """True for programs that peel (read previous_Z); a classic item buffer does not."""
        return any(op.name == "rdp" for word in self.words for op in word)

    def ops(self, name: str) -> int:
        return sum(op.name == name for word in self.words for op in word)


@lru_cache(maxsize=1)
def isa() -> dict:
    with open(HERE / "isa.toml", "rb") as f:
        return tomllib.load(f)["op"]


def _operand_code(tok: str, want: str, where: str) -> int:
    if want == "c":
        if tok not in COND_REGS:
            raise ProgramError(f"{where}: operand {tok!r} should be a condition register c0..c7")
        return COND_REGS[tok]
    if want == "d":
        if tok not in DEPTH_REGS:
            raise ProgramError(f"{where}: operand {tok!r} should be a depth register z, zb or pz")
        return DEPTH_REGS[tok]
    if tok != want:
        raise ProgramError(f"{where}: operand {tok!r} should be {want!r}")
    return DEPTH_REGS[tok]


def assemble(text: str, source: str = "<program>") -> Program:
    """Assemble program text; raises ProgramError naming the source and line."""
    table = isa()
    name, order = Path(source).stem, "front_to_back"
    words, code = [], []
    for lineno, raw in enumerate(text.splitlines(), 1):
        where = f"{source}:{lineno}"
        line = raw.split("#")[0].strip()
        if not line:
            continue
        if line.startswith("."):
            parts = line.split()
            if parts[0] == ".name" and len(parts) == 2:
                name = parts[1]
            elif parts[0] == ".order" and len(parts) == 2 and parts[1] in ("front_to_back", "back_to_front"):
                order = parts[1]
            else:
                raise ProgramError(f"{where}: unknown directive {line!r}; expected .name NAME or "
                                   f".order front_to_back|back_to_front")
            continue
        word, written = [], set()
        for text_op in (t.strip() for t in line.split(";")):
            if not text_op:
                continue
            mnemonic, _, rest = text_op.partition(" ")
            if mnemonic not in OPCODES:
                raise ProgramError(f"{where}: unknown op {mnemonic!r}; expected one of {', '.join(OPCODES)}")
            operands = tuple(t.strip() for t in rest.split(",")) if rest.strip() else ()
            sig = SIGNATURE[mnemonic]
            if len(operands) != len(sig):
                raise ProgramError(f"{where}: {mnemonic} takes {len(sig)} operand(s), got {len(operands)}")
            regs = [_operand_code(tok, want, where) for tok, want in zip(operands, sig)]
            spec = table[mnemonic]
            op = Op(mnemonic, operands, spec["kind"], int(spec["cycles"]), spec["delay"], spec["traffic"],
                    spec["resource"])
            clash = set(op.reads()) & written
            if clash:
                raise ProgramError(f"{where}: {mnemonic} reads {sorted(clash)[0]} written in the same word; "
                                   f"move it to the next line")
            written |= set(op.writes())
            word.append(op)
            regs += [-1] * (3 - len(regs))
            code.append([OPCODES[mnemonic]] + regs)
        if len(word) > MAX_OPS_PER_WORD:
            raise ProgramError(f"{where}: {len(word):,} ops in one word; a micro-instruction word has at most "
                               f"{MAX_OPS_PER_WORD}")
        if word:
            words.append(tuple(word))
    if not words:
        raise ProgramError(f"{source}: the program has no micro-instructions")
    if len(words) > MAX_WORDS:
        raise ProgramError(f"{source}: the program has {len(words):,} micro-instruction words; a fragment program "
                           f"has at most {MAX_WORDS:,}")
    prog = Program(name, order, tuple(words), np.array(code, np.int32).reshape(-1, 4), source)
    if not any(op.name == "rdz" for w in prog.words for op in w):
        raise ProgramError(f"{source}: the program never reads Z_buffer (rdz)")
    return prog


def load_program(path: str | Path) -> Program:
    path = Path(path)
    return assemble(read_text(path, "program", ProgramError), str(path))


def builtin_program(name: str) -> Program:
    return load_program(PROGRAM_DIR / BUILTIN_PROGRAMS[name])
