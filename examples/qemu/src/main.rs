//! The entry: on a Cortex-M (cortex-m-rt, semihosting to the host's stdout, exit code through
//! semihosting), or on the host (stdout, exit code).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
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

    /// Exactly 1,000 instructions.
    #[inline(always)]
    fn thousand_nops() {
        // SAFETY: no operands, no effect but time.
        unsafe { core::arch::asm!(".rept 1000", "nop", ".endr", options(nomem, nostack)) }
    }

    /// Instructions since start, from SysTick (a 24-bit down-counter on the core clock): under
    /// `qemu -icount shift=0` every instruction takes 1 ns of virtual time, so ticks are
    /// proportional to instructions; the ratio is calibrated on a run of 100,000 `nop`s. Each
    /// call adds the ticks since the previous one (calls must come less than 2²⁴ ticks apart).
    struct Clock {
        last: u32,
        ticks: u64,
        per_tick: f64,
    }

    impl Clock {
        fn now(&mut self) -> u64 {
            let current = cortex_m::peripheral::SYST::get_current();
            self.ticks += u64::from(self.last.wrapping_sub(current) & 0x00ff_ffff);
            self.last = current;
            (self.ticks as f64 * self.per_tick) as u64
        }
    }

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
        let t0 = clock.now();
        for _ in 0..100 {
            thousand_nops();
        }
        let ticks = (clock.now() - t0).max(1);
        clock.per_tick = 100_000.0 / ticks as f64;
        let ok = match hio::hstdout() {
            Ok(stream) => qemu_firmware::run(&mut Out(stream), &mut || clock.now()),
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
    std::process::exit(if qemu_firmware::run(&mut Out, &mut || 0) {
        0
    } else {
        1
    });
}
