#!/usr/bin/env python3
"""Worst-case stack depth of an AVR image by static analysis of its disassembly.

Usage: avr_stack.py IMAGE.elf [--objdump avr-objdump] [--flash BYTES] [--icall-ok NAME_PART]...

Method: split `avr-objdump -d` into functions at their symbols; for each function count the
bytes its prologue and body put on the stack (push, the `rcall .+0` / `push r1` frame idiom,
and `in r28,SP` ... `sbiw`/`subi`+`sbci r29` frame allocation); follow call/rcall (+2 bytes of
return address) and tail jumps (jmp/rjmp to another function, or falling through into the
next one) to the callees; a call into the function's own body (libgcc's local subroutines)
costs its 2-byte return address; take the deepest path from `main` (+2 for the start-up code's call)
and add the deepest interrupt handler (__vector_N, +2 for the interrupt's return address;
handlers do not re-enable interrupts, so they never nest). Recursion or an indirect call
(icall) makes the bound unknown and is an error, except in functions named with --icall-ok
(the bootloader's jump into the application, which never returns). Tail jumps are charged on top of the caller's
frame, which over-estimates when the caller has already popped its frame.

Prints one line "stack_bytes=<N> main=<M> isr=<I> (<deepest handler>)" and the deepest path.
"""
import re
import subprocess
import sys

SYM = re.compile(r"^([0-9a-f]+) <(.+)>:$")
INS = re.compile(r"^\s*([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t(\S+)\s*(.*)$")
TARGET = re.compile(r";\s*0x([0-9a-f]+)")
ABS = re.compile(r"^0x([0-9a-f]+)")
# rcall/rjmp wrap around the 8 KiB address space of the ATmega8535/ATmega8; objdump prints the
# unwrapped target. --flash gives another part's size (32768 for the ATmega328P).
FLASH = 8192


def disassemble(elf, objdump):
    out = subprocess.run([objdump, "-d", elf], check=True, capture_output=True, text=True).stdout
    funcs = []  # (addr, name, [(addr, mnemonic, operands)])
    for line in out.splitlines():
        m = SYM.match(line)
        if m:
            funcs.append((int(m.group(1), 16), m.group(2), []))
            continue
        m = INS.match(line)
        if m and funcs:
            funcs[-1][2].append((int(m.group(1), 16), m.group(2), m.group(3)))
    return funcs


def analyse(funcs, icall_ok):
    by_addr = {a: name for a, name, _ in funcs}
    own, calls, tails, problems = {}, {}, {}, {}
    names = [name for _, name, _ in funcs]
    for idx, (start, name, ins) in enumerate(funcs):
        stack = 0
        frame = 0
        cs, ts, bad = set(), set(), []
        saw_sp = False
        for k, (addr, mn, ops) in enumerate(ins):
            nxt = ins[k + 1][0] if k + 1 < len(ins) else None
            if mn == "push":
                stack += 1
            elif mn == "in" and ops.startswith("r28, 0x3d"):
                saw_sp = True
            elif saw_sp and mn == "sbiw" and ops.startswith("r28,"):
                frame = max(frame, int(ops.split(",")[1].strip().split()[0], 0))
            elif saw_sp and mn == "subi" and ops.startswith("r28,"):
                frame = max(frame, int(ops.split(",")[1].strip().split()[0], 0))
            elif mn in ("rcall", "call"):
                m = TARGET.search(ops) or ABS.match(ops)
                tgt = int(m.group(1), 16) % FLASH if m else None
                if mn == "rcall" and ops.startswith(".+0"):
                    stack += 2  # frame allocation idiom
                elif tgt is not None and ins and start < tgt <= ins[-1][0]:
                    stack += 2  # a local subroutine inside this function (libgcc does this)
                elif tgt in by_addr:
                    cs.add(by_addr[tgt])
                else:
                    bad.append("call into the middle of a function at 0x%x" % (tgt or -1))
            elif mn in ("rjmp", "jmp"):
                m = TARGET.search(ops) or ABS.match(ops)
                tgt = int(m.group(1), 16) % FLASH if m else None
                if tgt in by_addr and by_addr[tgt] != name and tgt != start:
                    ts.add(by_addr[tgt])
            elif mn in ("icall", "eicall") and not any(p in name for p in icall_ok):
                bad.append("indirect call")
        ends = ("ret", "reti", "rjmp", "jmp", "ijmp")
        if any(p in name for p in icall_ok):
            ends += ("icall",)  # the jump into the application does not come back
        if ins and ins[-1][1] not in ends and idx + 1 < len(funcs):
            ts.add(names[idx + 1])  # falls through into the next function
        own[name] = stack + frame
        calls[name] = cs
        tails[name] = ts
        if bad:
            problems[name] = bad
    return own, calls, tails, problems


def worst(name, own, calls, tails, problems, memo, active):
    if name in memo:
        return memo[name]
    if name in active:
        raise SystemExit("avr_stack: recursion through %s: no static bound" % name)
    if name in problems:
        raise SystemExit("avr_stack: %s: %s: no static bound" % (name, "; ".join(problems[name])))
    active.add(name)
    best, path = 0, []
    for c in calls.get(name, ()):
        d, p = worst(c, own, calls, tails, problems, memo, active)
        if d + 2 > best:
            best, path = d + 2, p
    for t in tails.get(name, ()):
        d, p = worst(t, own, calls, tails, problems, memo, active)
        if d > best:
            best, path = d, p
    active.discard(name)
    memo[name] = (own.get(name, 0) + best, ["%s(%d)" % (name, own.get(name, 0))] + path)
    return memo[name]


def main():
    elf = sys.argv[1]
    objdump = "avr-objdump"
    if "--objdump" in sys.argv:
        objdump = sys.argv[sys.argv.index("--objdump") + 1]
    icall_ok = [sys.argv[i + 1] for i, a in enumerate(sys.argv) if a == "--icall-ok"]
    global FLASH
    if "--flash" in sys.argv:
        FLASH = int(sys.argv[sys.argv.index("--flash") + 1], 0)
    own, calls, tails, problems = analyse(disassemble(elf, objdump), icall_ok)
    memo = {}
    m, mpath = worst("main", own, calls, tails, problems, memo, set())
    isr, ipath, iname = 0, [], "none"
    for name in own:
        if re.match(r"^__vector_\d+$", name):
            d, p = worst(name, own, calls, tails, problems, memo, set())
            if d + 2 > isr:
                isr, ipath, iname = d + 2, p, name
    total = 2 + m + isr
    print("stack_bytes=%d main=%d isr=%d (%s)" % (total, m + 2, isr, iname))
    print("  main path: " + " -> ".join(mpath))
    print("  isr path:  " + " -> ".join(ipath))


if __name__ == "__main__":
    main()
