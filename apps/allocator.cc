// SPDX-License-Identifier: BSD-3-Clause
// Compiled into the rise command and the benchmarks when they link jemalloc
// (rise_use_allocator). An online solver's vectors grow with every update,
// so glibc's malloc kept handing out fresh pages: on this project's VM a
// page fault costs about 10 us, and an online BA feed spent a third of its
// time in them (docs/benchmarks.md). jemalloc reuses what it freed, and huge
// pages take 512 faults down to one.

// jemalloc reads its options from this symbol; MALLOC_CONF in the
// environment still overrides them. Freed pages are kept, not returned
// (dirty and muzzy decay off): returning them split the huge pages, and
// ladybug-73's last ten cameras paid for the faults again (7.0 against 5.8
// ms per update). A run's resident memory is then its peak.
extern "C" {
extern const char* malloc_conf;
const char* malloc_conf = "thp:always,dirty_decay_ms:-1,muzzy_decay_ms:-1";
}
