//! What the two fault injectors (capture's and the link's, after smoltcp's `phy::FaultInjector`)
//! share: every rate is a probability per frame, an `f64` in [0, 1], checked when the injector
//! is made so a typo fails at start rather than as a silently saturated rate.

/// A configured rate that is not a probability.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault rate `{name}` is {value}, not a probability in [0, 1]")]
pub struct InvalidRate {
    pub name: &'static str,
    pub value: f64,
}

/// The first of the named rates outside [0, 1] (NaN included).
pub fn check_rates(rates: &[(&'static str, f64)]) -> Result<(), InvalidRate> {
    match rates.iter().find(|(_, p)| !(0.0..=1.0).contains(p)) {
        Some(&(name, value)) => Err(InvalidRate { name, value }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_outside_the_unit_interval_are_named() {
        assert_eq!(check_rates(&[("drop", 0.0), ("corrupt", 1.0)]), Ok(()));
        assert_eq!(
            check_rates(&[("drop", 0.5), ("corrupt", 5.0)]),
            Err(InvalidRate {
                name: "corrupt",
                value: 5.0
            })
        );
        assert!(check_rates(&[("drop", f64::NAN)]).is_err());
        assert!(check_rates(&[("drop", -0.1)]).is_err());
    }
}
