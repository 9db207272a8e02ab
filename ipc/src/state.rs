//! The life-cycle states of a stage, as its heartbeat reports them ([`crate::Heartbeat`]'s
//! `state` code): part of the contract, since the supervisor, the tools and clients in other
//! languages read them. The stage runtime (`touchplan-runtime`) reports them.

/// The life-cycle states of a stage, as its heartbeat reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum StageState {
    /// Setting up; not yet doing its job.
    Starting = 0,
    /// Set up and waiting for its inputs.
    Ready = 1,
    /// Doing its job.
    Running = 2,
    /// Running with reduced function (missing inputs, holding).
    Degraded = 3,
    /// Cannot do its job; the supervisor should act.
    Fault = 4,
    /// Ending.
    Stopping = 5,
}

impl StageState {
    /// From the heartbeat code.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => Self::Starting,
            1 => Self::Ready,
            2 => Self::Running,
            3 => Self::Degraded,
            4 => Self::Fault,
            5 => Self::Stopping,
            _ => return None,
        })
    }

    /// Whether a stage in this state may report `next` (a change; the same state is no
    /// transition). A stage is Ready before it runs; from Running, Degraded and Fault it may go
    /// to any of Ready, Running, Degraded, Fault (a drive that recovers from its fault runs
    /// again; the supervisor's policy decides what a Fault costs); nothing returns to Starting
    /// (a standby's promotion is a new start, done by the stage runtime's `Stage::standby`
    /// itself), and nothing follows Stopping.
    ///
    /// ```
    /// use touchplan_ipc::StageState::*;
    /// assert!(Starting.can_become(Ready));
    /// assert!(!Starting.can_become(Running)); // Ready first
    /// assert!(Fault.can_become(Running));
    /// assert!(!Stopping.can_become(Running));
    /// ```
    pub fn can_become(self, next: Self) -> bool {
        use StageState::*;
        match (self, next) {
            (_, Starting) | (Stopping, _) => false,
            (Starting, Ready | Fault | Stopping) => true,
            (Starting, Running | Degraded) => false,
            (Ready | Running | Degraded | Fault, _) => true,
        }
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Ready => "ready",
            Self::Running => "running",
            Self::Degraded => "degraded",
            Self::Fault => "fault",
            Self::Stopping => "stopping",
        }
    }
}

impl std::fmt::Display for StageState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::StageState::{self, *};

    const ALL: [StageState; 6] = [Starting, Ready, Running, Degraded, Fault, Stopping];

    /// The table written out pair by pair (rows: from, columns: to, in the order of `ALL`),
    /// independent of `can_become`'s match arms.
    #[test]
    fn the_transition_table() {
        #[rustfmt::skip]
        let allowed = [
            //          St     Rd     Run    Deg    Flt    Stop
            /* St  */ [false, true,  false, false, true,  true],
            /* Rd  */ [false, false, true,  true,  true,  true],
            /* Run */ [false, true,  false, true,  true,  true],
            /* Deg */ [false, true,  true,  false, true,  true],
            /* Flt */ [false, true,  true,  true,  false, true],
            /* Stop*/ [false, false, false, false, false, false],
        ];
        for (i, from) in ALL.iter().enumerate() {
            for (j, to) in ALL.iter().enumerate() {
                if i == j {
                    continue; // the same state is no transition
                }
                assert_eq!(from.can_become(*to), allowed[i][j], "{from} -> {to}");
            }
        }
    }

    #[test]
    fn codes_round_trip() {
        for s in ALL {
            assert_eq!(StageState::from_code(s as u32), Some(s));
        }
        assert_eq!(StageState::from_code(6), None);
    }
}
