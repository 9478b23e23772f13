//! Jerk-limited action commands for hardware (rsruckig): each control step moves every actuator's
//! command towards the planner's action along a time-optimal trajectory that respects per-actuator
//! velocity, acceleration and jerk limits, and stays in [-1, 1]. Off (a pass-through) in paper
//! reproductions.

use rsruckig::prelude::*;

/// Per-actuator limits, in action units per second (and per s², s³).
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    pub jerk: Vec<f64>,
}

impl Limits {
    /// The same limits for every actuator.
    pub fn uniform(dofs: usize, velocity: f64, acceleration: f64, jerk: f64) -> Self {
        Self {
            velocity: vec![velocity; dofs],
            acceleration: vec![acceleration; dofs],
            jerk: vec![jerk; dofs],
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("command filter: limits for {got} actuators, the filter has {expected}")]
    Dimension { expected: usize, got: usize },
    #[error("command filter: limit {name}[{index}] = {value} must be positive and finite")]
    Limit {
        name: &'static str,
        index: usize,
        value: f64,
    },
    #[error("command filter: {0}")]
    Ruckig(String),
}

struct Otg {
    ruckig: Ruckig<0, ThrowErrorHandler>,
    input: InputParameter<0>,
    output: OutputParameter<0>,
}

/// Filters planner actions into commands; a pass-through when built without limits.
pub struct CommandFilter {
    otg: Option<Otg>,
    command: Vec<f32>,
}

impl CommandFilter {
    pub fn pass_through(dofs: usize) -> Self {
        Self {
            otg: None,
            command: vec![0.0; dofs],
        }
    }

    /// A filter at control period `dt` with `limits`, starting at rest at command 0.
    pub fn new(dofs: usize, dt: f64, limits: Limits) -> Result<Self, FilterError> {
        for (name, v) in [
            ("velocity", &limits.velocity),
            ("acceleration", &limits.acceleration),
            ("jerk", &limits.jerk),
        ] {
            if v.len() != dofs {
                return Err(FilterError::Dimension {
                    expected: dofs,
                    got: v.len(),
                });
            }
            if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !(x.is_finite() && **x > 0.0)) {
                return Err(FilterError::Limit { name, index, value });
            }
        }
        let mut input = InputParameter::new(Some(dofs));
        for i in 0..dofs {
            input.max_velocity[i] = limits.velocity[i];
            input.max_acceleration[i] = limits.acceleration[i];
            input.max_jerk[i] = limits.jerk[i];
        }
        input.min_position = Some(DataArrayOrVec::new(Some(dofs), -1.0));
        input.max_position = Some(DataArrayOrVec::new(Some(dofs), 1.0));
        Ok(Self {
            otg: Some(Otg {
                ruckig: Ruckig::new(Some(dofs), dt),
                input,
                output: OutputParameter::new(Some(dofs)),
            }),
            command: vec![0.0; dofs],
        })
    }

    /// Back to rest at command 0 (a new episode).
    pub fn reset(&mut self) {
        self.command.fill(0.0);
        if let Some(o) = &mut self.otg {
            o.ruckig.reset();
            for i in 0..self.command.len() {
                o.input.current_position[i] = 0.0;
                o.input.current_velocity[i] = 0.0;
                o.input.current_acceleration[i] = 0.0;
            }
        }
    }

    /// The command for this step, heading for `target` (the planner's action).
    pub fn filter(&mut self, target: &[f32]) -> Result<&[f32], FilterError> {
        assert_eq!(target.len(), self.command.len(), "command filter: target dimension");
        let Some(o) = &mut self.otg else {
            self.command.copy_from_slice(target);
            return Ok(&self.command);
        };
        for (i, &t) in target.iter().enumerate() {
            o.input.target_position[i] = (t as f64).clamp(-1.0, 1.0);
            o.input.target_velocity[i] = 0.0;
            o.input.target_acceleration[i] = 0.0;
        }
        o.ruckig
            .update(&o.input, &mut o.output)
            .map_err(|e| FilterError::Ruckig(e.to_string()))?;
        o.output.pass_to_input(&mut o.input);
        for (i, c) in self.command.iter_mut().enumerate() {
            *c = o.output.new_position[i] as f32;
        }
        Ok(&self.command)
    }

    /// The current command state (position, velocity, acceleration) of each actuator, if filtering.
    pub fn state(&self) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        self.otg.as_ref().map(|o| {
            let n = self.command.len();
            (
                (0..n).map(|i| o.input.current_position[i]).collect(),
                (0..n).map(|i| o.input.current_velocity[i]).collect(),
                (0..n).map(|i| o.input.current_acceleration[i]).collect(),
            )
        })
    }
}
