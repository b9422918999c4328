//! The entry: on a Cortex-M (cortex-m-rt, semihosting to the host's stdout, exit code through
//! semihosting), or on the host (stdout, exit code).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
// `bare` and `bare-f32` use none of the clock, the stack painting or the report.
#[cfg_attr(any(feature = "bare", feature = "bare-f32"), allow(dead_code))]
mod target {
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hio};

    /// Semihosting's stdout as a `core::fmt::Write`.
    struct Out(hio::HostStream);

    impl core::fmt::Write for Out {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            self.0.write_all(s.as_bytes()).map_err(|_| core::fmt::Error)
        }
    }

    /// Ten copies of a string literal.
    macro_rules! ten {
        ($s:expr) => {
            concat!($s, $s, $s, $s, $s, $s, $s, $s, $s, $s)
        };
    }

    /// One thousand `nop`s on lines of their own (not `.rept`, whose size LLVM's branch
    /// relaxation cannot see: the loop's branch around it was out of range at `opt-level = "s"`).
    macro_rules! thousand_nops {
        () => {
            ten!(ten!(ten!("nop\n")))
        };
    }

    /// `n` times a block of 1,000 `nop`s, and its loop's own instructions.
    #[inline(never)]
    fn nops_1000(n: u32) {
        for _ in 0..n {
            // SAFETY: no operands, no effect but time.
            unsafe { core::arch::asm!(thousand_nops!(), options(nomem, nostack)) }
        }
    }

    /// `n` times a block of 2,000 `nop`s, and the same loop's instructions as [`nops_1000`]:
    /// the difference of the two is exactly `1,000 n` instructions. (The calibration was once
    /// 100 inlined blocks: 200 KB of `nop`s in every program's text.)
    #[inline(never)]
    fn nops_2000(n: u32) {
        for _ in 0..n {
            // SAFETY: no operands, no effect but time.
            unsafe { core::arch::asm!(thousand_nops!(), thousand_nops!(), options(nomem, nostack)) }
        }
    }

    /// Instructions since start, from SysTick (a 24-bit down-counter on the core clock): under
    /// `qemu -icount shift=0` every instruction takes 1 ns of virtual time, so ticks are
    /// proportional to instructions; the ratio is calibrated on 100,000 `nop`s (the difference of
    /// two loops). Each call adds the ticks since the previous one (calls must come less than 2²⁴
    /// ticks apart).
    struct Clock {
        last: u32,
        ticks: u64,
        per_tick: f64,
    }

    impl qemu_firmware::Meter for Clock {
        fn instructions(&mut self) -> u64 {
            self.now()
        }
        fn repaint_stack(&mut self) {
            paint_stack();
        }
        fn stack_peak(&mut self) -> usize {
            stack_used()
        }
    }

    impl Clock {
        fn now(&mut self) -> u64 {
            let current = cortex_m::peripheral::SYST::get_current();
            self.ticks += u64::from(self.last.wrapping_sub(current) & 0x00ff_ffff);
            self.last = current;
            (self.ticks as f64 * self.per_tick) as u64
        }
    }

    extern "C" {
        static _stack_start: u32;
        static _stack_end: u32;
    }

    const PAINT: u32 = 0xdead_beef;

    /// Paints the free stack (from the end of the statics up to below the current frame) so that
    /// the deepest use can be found afterwards.
    #[inline(never)]
    fn paint_stack() {
        let sp = cortex_m::register::msp::read() as usize;
        // SAFETY: the linker's symbols bound the stack region; the words painted lie below the
        // current stack pointer (minus a margin), which nothing live occupies.
        unsafe {
            let mut p = core::ptr::addr_of!(_stack_end) as usize;
            while p + 256 < sp {
                core::ptr::write_volatile(p as *mut u32, PAINT);
                p += 4;
            }
        }
    }

    /// Bytes of stack used at the deepest point since `paint_stack`.
    fn stack_used() -> usize {
        // SAFETY: reads within the painted region only.
        unsafe {
            let (end, start) = (
                core::ptr::addr_of!(_stack_end) as usize,
                core::ptr::addr_of!(_stack_start) as usize,
            );
            let mut p = end;
            while p < start && core::ptr::read_volatile(p as *const u32) == PAINT {
                p += 4;
            }
            start - p
        }
    }

    /// `bare` and `bare-f32`: the controller alone (bench/mcu's text of one controller), no
    /// clock, report or plant; it exits with success when its commands stayed finite.
    #[cfg(any(feature = "bare", feature = "bare-f32"))]
    #[entry]
    fn main() -> ! {
        #[cfg(feature = "bare")]
        let u = qemu_firmware::controller_only(core::hint::black_box(1000));
        #[cfg(not(feature = "bare"))]
        let u = qemu_firmware::controller_only_f32(core::hint::black_box(1000));
        debug::exit(if u.is_finite() {
            debug::EXIT_SUCCESS
        } else {
            debug::EXIT_FAILURE
        });
        loop {}
    }

    #[cfg(not(any(feature = "bare", feature = "bare-f32")))]
    #[entry]
    fn main() -> ! {
        let Some(mut p) = cortex_m::Peripherals::take() else {
            debug::exit(debug::EXIT_FAILURE);
            loop {}
        };
        p.SYST
            .set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
        p.SYST.set_reload(0x00ff_ffff);
        p.SYST.clear_current();
        p.SYST.enable_counter();
        let mut clock = Clock {
            last: cortex_m::peripheral::SYST::get_current(),
            ticks: 0,
            per_tick: 1.0,
        };
        let n = core::hint::black_box(100);
        let t0 = clock.now();
        nops_1000(n);
        let t1 = clock.now();
        nops_2000(n);
        let ticks = (clock.now() - t1).saturating_sub(t1 - t0).max(1);
        clock.per_tick = 100_000.0 / ticks as f64;
        let ok = match hio::hstdout() {
            Ok(stream) => {
                let mut out = Out(stream);
                // `frames`: the cost of protocol frames alone (bench/frames).
                #[cfg(feature = "frames")]
                {
                    qemu_firmware::frame_costs(&mut out, &mut clock);
                    debug::exit(debug::EXIT_SUCCESS);
                }
                // `one` and `one-f32` link a single controller (for its text size).
                #[cfg(not(feature = "one-f32"))]
                let ok = qemu_firmware::run(&mut out, &mut clock);
                #[cfg(feature = "one-f32")]
                let ok = qemu_firmware::run_f32(&mut out, &mut clock);
                #[cfg(not(any(feature = "one", feature = "one-f32")))]
                let ok = qemu_firmware::run_f32(&mut out, &mut clock)
                    && qemu_firmware::run_f32_spread(&mut out, &mut clock)
                    && ok;
                #[cfg(feature = "casadi")]
                qemu_firmware::casadi_peer(&mut out, &mut clock);
                ok
            }
            Err(()) => false,
        };
        debug::exit(if ok {
            debug::EXIT_SUCCESS
        } else {
            debug::EXIT_FAILURE
        });
        loop {}
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo) -> ! {
        debug::exit(debug::EXIT_FAILURE);
        loop {}
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    struct Out;
    impl core::fmt::Write for Out {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            print!("{s}");
            Ok(())
        }
    }
    struct Nothing;
    impl qemu_firmware::Meter for Nothing {
        fn instructions(&mut self) -> u64 {
            0
        }
        fn repaint_stack(&mut self) {}
        fn stack_peak(&mut self) -> usize {
            0
        }
    }
    let ok = qemu_firmware::run(&mut Out, &mut Nothing);
    let ok = qemu_firmware::run_f32(&mut Out, &mut Nothing) && ok;
    let ok = qemu_firmware::run_f32_spread(&mut Out, &mut Nothing) && ok;
    std::process::exit(if ok { 0 } else { 1 });
}
