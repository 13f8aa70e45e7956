//! Exact sums of `f64` whose result does not depend on the order of the terms.
//!
//! A global sum over balls (a wall's force, a specimen's solid volume, the equilibrium
//! ratio, the produced mass) must give the same bits whatever the memory order of the
//! balls, the thread count or, later, the split over MPI ranks (docs/physics.md §1.6).
//! Floating-point addition is not associative, so [`ExactSum`] keeps the sum exactly, as a
//! long fixed-point number covering every finite `f64` (Kulisch's accumulator), and rounds
//! once at the end. Integer addition is associative, so any order of `add` and `merge`
//! gives the same state and the same result.
//!
//! The number is held in 32-bit digits stored in `i64` slots. Adding a term touches three
//! slots and never carries; the carries are resolved when the value is read, or after
//! 2^30 additions, long before a slot could overflow.

/// Bits per digit.
const BITS: u32 = 32;
/// Digits: 2^-1074 (the least subnormal) is bit 0; the largest finite value's top bit is
/// bit 2097; two more digits hold the carries of 2^31 terms and the sign.
const DIGITS: usize = 68;
/// Additions between carry resolutions; each moves a slot by less than 2^32, so a slot
/// stays below 2^62 in magnitude.
const CARRY_EVERY: u32 = 1 << 30;
const MASK: i64 = (1 << BITS) - 1;

/// An exact, order-independent accumulator of `f64` terms.
///
/// ```
/// use sanding::exact::ExactSum;
/// let mut s = ExactSum::new();
/// for x in [1e300, 1.0, -1e300] {
///     s.add(x);
/// }
/// assert_eq!(s.value(), 1.0); // a plain `f64` sum gives 0
/// ```
#[derive(Clone, Debug)]
pub struct ExactSum {
    digits: [i64; DIGITS],
    adds: u32,
    /// Sum of the non-finite terms (0 when there are none): ±∞ or NaN, which are
    /// order-independent under IEEE addition.
    special: f64,
}

impl Default for ExactSum {
    fn default() -> Self {
        Self::new()
    }
}

impl ExactSum {
    pub const fn new() -> Self {
        Self {
            digits: [0; DIGITS],
            adds: 0,
            special: 0.0,
        }
    }

    /// Adds one term, exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as u32;
        if exp == 0x7ff {
            self.special += x;
            return;
        }
        let frac = bits & ((1u64 << 52) - 1);
        // x = m · 2^(p − 1074): subnormals have no hidden bit and p = 0.
        let (m, p) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | (1u64 << 52), exp - 1)
        };
        if m == 0 {
            return;
        }
        let (k, s) = ((p / BITS) as usize, p % BITS);
        let v = (m as u128) << s;
        let parts = [
            (v as u64 & MASK as u64) as i64,
            ((v >> BITS) as u64 & MASK as u64) as i64,
            (v >> (2 * BITS)) as i64,
        ];
        let d = &mut self.digits[k..k + 3];
        if bits >> 63 == 1 {
            d[0] -= parts[0];
            d[1] -= parts[1];
            d[2] -= parts[2];
        } else {
            d[0] += parts[0];
            d[1] += parts[1];
            d[2] += parts[2];
        }
        self.adds += 1;
        if self.adds == CARRY_EVERY {
            self.carry();
        }
    }

    /// Adds every term of `xs`.
    pub fn add_all(&mut self, xs: impl IntoIterator<Item = f64>) {
        for x in xs {
            self.add(x);
        }
    }

    /// Adds another accumulator's terms (exact, so `merge` and `add` commute).
    pub fn merge(&mut self, other: &ExactSum) {
        if self.adds as u64 + other.adds as u64 >= CARRY_EVERY as u64 {
            self.carry();
            let mut o = other.clone();
            o.carry();
            self.add_digits(&o);
            self.adds = 2;
            self.carry();
        } else {
            self.add_digits(other);
            self.adds += other.adds;
        }
        self.special += other.special;
    }

    fn add_digits(&mut self, other: &ExactSum) {
        for (a, b) in self.digits.iter_mut().zip(&other.digits) {
            *a += b;
        }
    }

    /// Resolves the carries: every digit but the top one into [0, 2^32).
    fn carry(&mut self) {
        carry(&mut self.digits);
        self.adds = 0;
    }

    /// The sum, rounded once to the nearest `f64` (ties to even). A sum of finite terms
    /// too large for `f64` gives ±∞; any NaN term, or +∞ and −∞ together, gives NaN.
    pub fn value(&self) -> f64 {
        if self.special != 0.0 {
            return self.special;
        }
        let mut d = self.digits;
        carry(&mut d);
        let negative = d[DIGITS - 1] < 0;
        if negative {
            for x in d.iter_mut() {
                *x = -*x;
            }
            carry(&mut d);
        }
        let Some(top) = d.iter().rposition(|&x| x != 0) else {
            return 0.0;
        };
        // The top three digits (at least 65 significant bits), with a sticky bit for any
        // digit below them: one correctly rounded conversion, then an exact scaling.
        let digit = |i: isize| if i < 0 { 0 } else { d[i as usize] as u128 };
        let t = top as isize;
        let mut m = (digit(t) << (2 * BITS)) | (digit(t - 1) << BITS) | digit(t - 2);
        if t >= 3 && d[..top - 2].iter().any(|&x| x != 0) {
            m |= 1;
        }
        let magnitude = scale(m as f64, BITS as i32 * (t as i32 - 2) - 1074);
        if negative {
            -magnitude
        } else {
            magnitude
        }
    }
}

/// Length of [`ExactSum::to_words`].
pub const WORDS: usize = DIGITS + 3;

impl ExactSum {
    /// The accumulator as integers whose element-wise sum over several accumulators (as an
    /// MPI sum does) is, through [`ExactSum::from_words`], the accumulator of all their terms.
    /// The digits are carried first, so each is below 2^32 and a sum over up to 2^30
    /// processes cannot overflow; the last three words count the +∞, −∞ and NaN sums.
    pub fn to_words(&self) -> [i64; WORDS] {
        let mut w = [0i64; WORDS];
        let mut d = self.digits;
        carry(&mut d);
        w[..DIGITS].copy_from_slice(&d);
        let s = self.special;
        w[DIGITS] = (s == f64::INFINITY) as i64;
        w[DIGITS + 1] = (s == f64::NEG_INFINITY) as i64;
        w[DIGITS + 2] = s.is_nan() as i64;
        w
    }

    /// The accumulator of [`ExactSum::to_words`]' words, or of their element-wise sum.
    pub fn from_words(w: &[i64; WORDS]) -> Self {
        let mut s = ExactSum::new();
        s.digits.copy_from_slice(&w[..DIGITS]);
        s.carry();
        let (pos, neg, nan) = (w[DIGITS] > 0, w[DIGITS + 1] > 0, w[DIGITS + 2] > 0);
        s.special = if nan || (pos && neg) {
            f64::NAN
        } else if pos {
            f64::INFINITY
        } else if neg {
            f64::NEG_INFINITY
        } else {
            0.0
        };
        s
    }
}

impl FromIterator<f64> for ExactSum {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        let mut s = ExactSum::new();
        s.add_all(iter);
        s
    }
}

/// The exact sum of `xs`, rounded once: the same bits for any order of the terms.
pub fn exact_sum(xs: impl IntoIterator<Item = f64>) -> f64 {
    xs.into_iter().collect::<ExactSum>().value()
}

fn carry(d: &mut [i64; DIGITS]) {
    let mut c = 0i64;
    for x in d.iter_mut().take(DIGITS - 1) {
        let v = *x + c;
        *x = v & MASK;
        c = v >> BITS; // arithmetic shift: floor division, so negative carries work too
    }
    d[DIGITS - 1] += c;
}

/// `x · 2^e`, exact whenever the result is a normal number.
fn scale(mut x: f64, mut e: i32) -> f64 {
    let pow2 = |k: i32| f64::from_bits(((k + 1023) as u64) << 52);
    while e > 1000 {
        x *= pow2(1000);
        e -= 1000;
    }
    // x ≥ 1 here, so one step of 2^-1000 stays normal and exact.
    while e < -1000 {
        x *= pow2(-1000);
        e += 1000;
    }
    x * pow2(e)
}

#[cfg(test)]
mod tests {
    #[test]
    fn words_summed_over_accumulators_give_the_sum_of_all_terms() {
        let terms: Vec<f64> = (0..3000)
            .map(|k| ((k * 7919 % 1000) as f64 - 500.0) * 10f64.powi(k % 40 - 20))
            .collect();
        let want = exact_sum(terms.iter().copied());
        let mut words = [0i64; WORDS];
        for part in terms.chunks(700) {
            for (w, x) in words
                .iter_mut()
                .zip(part.iter().copied().collect::<ExactSum>().to_words())
            {
                *w += x;
            }
        }
        assert_eq!(ExactSum::from_words(&words).value(), want);
        assert_ne!(
            want,
            terms.iter().sum::<f64>(),
            "the plain sum must differ for the test to bite"
        );
        // Non-finite terms follow IEEE addition.
        let w = |x: f64| std::iter::once(x).collect::<ExactSum>().to_words();
        let add = |a: [i64; WORDS], b: [i64; WORDS]| {
            let mut c = a;
            c.iter_mut().zip(b).for_each(|(x, y)| *x += y);
            ExactSum::from_words(&c).value()
        };
        assert_eq!(add(w(f64::INFINITY), w(1.0)), f64::INFINITY);
        assert_eq!(
            add(w(f64::NEG_INFINITY), w(f64::NEG_INFINITY)),
            f64::NEG_INFINITY
        );
        assert!(add(w(f64::INFINITY), w(f64::NEG_INFINITY)).is_nan());
        assert!(add(w(f64::NAN), w(1.0)).is_nan());
    }

    use super::*;
    use rand::{seq::SliceRandom, Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn wide_terms(n: usize, rng: &mut Pcg64) -> Vec<f64> {
        (0..n)
            .map(|_| {
                let m: f64 = rng.gen_range(-1.0..1.0);
                m * 2f64.powi(rng.gen_range(-60..60))
            })
            .collect()
    }

    #[test]
    fn cancellation_that_a_float_sum_loses_is_kept() {
        assert_eq!(exact_sum([1e300, 1.0, -1e300]), 1.0);
        let tiny = f64::from_bits(1); // least subnormal
        assert_eq!(exact_sum([tiny, f64::MAX, -f64::MAX]), tiny);
        assert_eq!(exact_sum([0.1, 0.2, -0.3]), {
            // 0.1 + 0.2 − 0.3 in exact binary arithmetic of the three doubles
            let q = |x: f64| x.to_bits() as i128 & ((1 << 52) - 1) | (1 << 52);
            // their ulps are 2^-56 (0.1), 2^-55 (0.2) and 2^-54 (0.3)
            (q(0.1) + 2 * q(0.2) - 4 * q(0.3)) as f64 * 2f64.powi(-56)
        });
        assert_eq!(exact_sum([]), 0.0);
        assert_eq!(exact_sum([-2.5]), -2.5);
        assert_eq!(exact_sum([-0.0]), 0.0);
    }

    #[test]
    fn fixed_point_terms_round_like_one_integer_conversion() {
        // Terms k · 2^-40 with |k| < 2^50: the exact sum is an i128, and `as f64` rounds
        // it correctly (to nearest, ties to even), the reference for `value`.
        let mut rng = Pcg64::seed_from_u64(11);
        for n in [1, 2, 3, 10, 1000] {
            let ks: Vec<i64> = (0..n)
                .map(|_| rng.gen_range(-(1i64 << 50)..(1i64 << 50)))
                .collect();
            let exact: i128 = ks.iter().map(|&k| k as i128).sum();
            let reference = exact as f64 * 2f64.powi(-40);
            let got = exact_sum(ks.iter().map(|&k| k as f64 * 2f64.powi(-40)));
            assert_eq!(got.to_bits(), reference.to_bits(), "n = {n}");
        }
        // A tie: 2^53 + 1 rounds to even (2^53), 2^53 + 3 up to 2^53 + 4.
        assert_eq!(exact_sum([9007199254740992.0, 1.0]), 9007199254740992.0);
        assert_eq!(
            exact_sum([9007199254740992.0, 2.0, 1.0]),
            9007199254740996.0
        );
        // Below the three top digits, a sticky bit still breaks the tie upwards.
        assert_eq!(
            exact_sum([9007199254740992.0, 1.0, 2f64.powi(-200)]),
            9007199254740994.0
        );
    }

    #[test]
    fn any_order_and_any_split_give_the_same_bits() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut xs = wide_terms(5000, &mut rng);
        let first = exact_sum(xs.iter().copied());
        for _ in 0..5 {
            xs.shuffle(&mut rng);
            assert_eq!(exact_sum(xs.iter().copied()).to_bits(), first.to_bits());
            let cut = rng.gen_range(0..xs.len());
            let mut a: ExactSum = xs[..cut].iter().copied().collect();
            let b: ExactSum = xs[cut..].iter().copied().collect();
            a.merge(&b);
            assert_eq!(a.value().to_bits(), first.to_bits());
        }
        // A plain sum of the same terms does depend on the order (the test would be empty
        // otherwise).
        let plain = |v: &[f64]| v.iter().sum::<f64>();
        let mut seen = std::collections::HashSet::new();
        for _ in 0..20 {
            xs.shuffle(&mut rng);
            seen.insert(plain(&xs).to_bits());
        }
        assert!(seen.len() > 1);
    }

    #[test]
    fn it_is_as_accurate_as_a_compensated_sum_or_better() {
        // Against the float sum in a sorted order with Neumaier compensation: agree to an ulp.
        let mut rng = Pcg64::seed_from_u64(3);
        let xs = wide_terms(2000, &mut rng);
        let (mut s, mut c) = (0.0f64, 0.0f64);
        for &x in &xs {
            let t = s + x;
            c += if s.abs() >= x.abs() {
                (s - t) + x
            } else {
                (x - t) + s
            };
            s = t;
        }
        let got = exact_sum(xs.iter().copied());
        assert!((got - (s + c)).abs() <= got.abs() * f64::EPSILON);
    }

    #[test]
    fn non_finite_terms_follow_ieee() {
        assert_eq!(exact_sum([1.0, f64::INFINITY]), f64::INFINITY);
        assert!(exact_sum([f64::INFINITY, f64::NEG_INFINITY]).is_nan());
        assert!(exact_sum([1.0, f64::NAN]).is_nan());
        assert_eq!(exact_sum([f64::MAX, f64::MAX]), f64::INFINITY);
        assert_eq!(exact_sum([-f64::MAX, -f64::MAX]), f64::NEG_INFINITY);
    }

    #[test]
    fn subnormal_and_carry_paths() {
        let tiny = f64::from_bits(1);
        assert_eq!(exact_sum([tiny; 3]), f64::from_bits(3));
        // Many equal terms: carries ripple across digits.
        let s = exact_sum(std::iter::repeat_n(0.75, 1 << 12));
        assert_eq!(s, 0.75 * 4096.0);
        // Borrow across digits: 2^64 − 2^-64.
        assert_eq!(exact_sum([2f64.powi(64), -(2f64.powi(-64))]), 2f64.powi(64));
        let mut a = ExactSum::new();
        a.adds = CARRY_EVERY - 1; // the next add resolves carries
        a.add(1.0);
        a.add(2.0);
        assert_eq!(a.value(), 3.0);
    }
}
