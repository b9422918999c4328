//! A deterministic in-suite fuzz: thousands of random edits of the reference models must each
//! give a model or diagnostics — never a panic — and every diagnostic must render.

use std::path::Path;

/// SplitMix64: a small, well-mixed deterministic generator.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

const PIECES: &[&str] = &[
    "(", ")", "[", "]", "{", "}", ",", ";", "=", "*=", "'", "^", "-", "/", "1e999", "deg", "ms",
    "param", "plant", "estimate", "in", "diag(", "I", "\n", "//", "/*", "\"", "->", "0", "-1",
];

fn mutate(rng: &mut Rng, text: &str) -> String {
    let mut bytes = text.as_bytes().to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(bytes.len().max(1));
        match rng.below(4) {
            0 => {
                let end = (at + 1 + rng.below(40)).min(bytes.len());
                bytes.drain(at..end);
            }
            1 => {
                let piece = PIECES[rng.below(PIECES.len())].as_bytes();
                bytes.splice(at..at, piece.iter().copied());
            }
            2 => {
                let from = rng.below(bytes.len().max(1));
                let len = rng.below(60).min(bytes.len() - from);
                let chunk: Vec<u8> = bytes[from..from + len].to_vec();
                bytes.splice(at..at, chunk);
            }
            _ => {
                if at < bytes.len() {
                    bytes[at] = rng.next() as u8;
                }
            }
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

#[test]
fn random_edits_never_panic() {
    let mut rng = Rng(0x1cc);
    let mut rejected = 0;
    for model in [
        "../models/rotpen.icm",
        "../models/standing.icm",
        "../models/tulip.icm",
    ] {
        let text = std::fs::read_to_string(model).expect("model exists");
        for _ in 0..400 {
            let edited = mutate(&mut rng, &text);
            let outcome = std::panic::catch_unwind(|| {
                let (map, result) = icc::load_str(Path::new("../models/edited.icm"), &edited);
                match result {
                    Ok(_) => false,
                    Err(icc::CheckError::Invalid(diags)) => {
                        assert!(!icc::diag::render(&map, &diags, false).is_empty());
                        true
                    }
                    Err(icc::CheckError::Io(_)) => true,
                    Err(icc::CheckError::Bug(m)) => panic!("internal error: {m}"),
                }
            });
            match outcome {
                Ok(r) => rejected += usize::from(r),
                Err(_) => panic!("the checker panicked on this input:\n{edited}"),
            }
        }
    }
    // Most random edits break a model; if none did, the mutator is not doing its job.
    assert!(
        rejected > 600,
        "only {rejected} of 1200 edits were rejected"
    );
}
