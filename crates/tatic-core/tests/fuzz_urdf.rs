//! A bounded mutation fuzzer for the URDF loader, without extra dependencies: the shipped
//! Panda and the 6-DoF test arm, truncated at many points and with bytes and tokens replaced
//! by a fixed-seed generator. Every input must give a model or an `Err`, never a panic; a
//! model that loads must evaluate its dynamics at q = 0 without panicking (its numbers may be
//! absurd: a mutated inertia is still a finite number). `TATIC_FUZZ_URDF=N` runs N
//! mutations per robot instead of the CI default (docs/reliability.md).

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};

use tatic_core::dynamics::{self, Data};
use tatic_core::urdf::model_from_urdf_str;

const PANDA: &str = include_str!("../../../python/tatic/models/robots/panda/panda.urdf");

/// xorshift64*: deterministic, good enough to pick positions and replacements.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: &[&str] = &[
    "", "0", "-1", "1e308", "-1e308", "nan", "inf", "NaN", "1e-320", "0 0 0", "1 2", "a b c",
    "revolute", "prismatic", "fixed", "floating", "continuous", "planar", "<", ">", "\"", "'",
    "</joint>", "<joint name='x' type='revolute'>", "<link name='x'/>", "&amp;", "&#0;",
    "\u{0}", "\u{FFFF}", "panda_link1", "panda_joint1", "world",
];

fn mutate(base: &str, rng: &mut Rng) -> String {
    let mut s = base.to_string();
    for _ in 0..1 + rng.below(4) {
        let mut at = rng.below(s.len());
        while !s.is_char_boundary(at) {
            at -= 1;
        }
        match rng.below(4) {
            0 => s.truncate(at), // cut anywhere
            1 => {
                // replace a token (a run of non-space, non-quote characters)
                let end = s[at..]
                    .find(|c: char| c.is_whitespace() || c == '"' || c == '\'' || c == '<')
                    .map_or(s.len(), |k| at + k);
                s.replace_range(at..end, TOKENS[rng.below(TOKENS.len())]);
            }
            2 => s.insert_str(at, TOKENS[rng.below(TOKENS.len())]),
            _ => {
                // delete a span
                let mut end = (at + 1 + rng.below(64)).min(s.len());
                while !s.is_char_boundary(end) {
                    end += 1;
                }
                s.replace_range(at..end, "");
            }
        }
    }
    s
}

fn check(text: &str) {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        if let Ok(model) = model_from_urdf_str(text, None) {
            let n = model.dof();
            let mut data = Data::new(&model);
            let z = vec![0.0; n];
            let mut tau = vec![0.0; n];
            dynamics::rnea(&model, &mut data, &z, &z, &z, &mut tau);
        }
    }));
    assert!(outcome.is_ok(), "the URDF loader panicked on:\n{text}");
}

#[test]
fn mutated_urdfs_never_panic() {
    let n: usize = std::env::var("TATIC_FUZZ_URDF").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
    for (seed, base) in [(0x9E37_79B9_7F4A_7C15u64, PANDA), (0xD1B5_4A32_D192_ED03, common::ARM6)] {
        let mut rng = Rng(seed);
        for _ in 0..n {
            check(&mutate(base, &mut rng));
        }
        // Every truncation point of the first 4 kB as well (a partial file on disk).
        for cut in (0..base.len().min(4096)).step_by(7) {
            if base.is_char_boundary(cut) {
                check(&base[..cut]);
            }
        }
    }
}
