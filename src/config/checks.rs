//! Every agent's learner from `[algo]` and its team's table (`[teams.<team>]`), each value
//! checked where it is put together, and the replay buffer's memory.

use crate::algo::settings::{EaConfig, Learner};
use crate::config::tables::{ConfigError, RunConfig};
use crate::data::augment::Groups;
use crate::env::EnvSpec;
use crate::env::scenarios::ScenarioKind;

impl RunConfig {
    /// Build and check every agent's learner; errors name `file` and the key.
    pub(super) fn learners_of(
        &self,
        spec: &EnvSpec,
        file: &str,
    ) -> Result<Vec<Learner>, ConfigError> {
        let err = |(key, message): (String, String)| ConfigError {
            file: file.to_string(),
            key,
            message,
        };
        for name in self.teams.keys() {
            if !spec.teams.iter().any(|(t, _)| t == name) {
                let known: Vec<&str> = spec.teams.iter().map(|(t, _)| t.as_str()).collect();
                let m = format!("{} has the teams {}", spec.scenario, known.join(", "));
                return Err(err((format!("teams.{name}"), m)));
            }
        }
        let mut out: Vec<Option<Learner>> = vec![None; spec.n_agents()];
        for (team, members) in &spec.teams {
            let learner = self.team_learner(team, members, spec).map_err(err)?;
            for &m in members {
                out[m] = Some(learner.clone());
            }
        }
        Ok(out
            .into_iter()
            .map(|l| l.expect("EnvSpec::check: the teams cover every agent"))
            .collect())
    }

    /// The learner of `team`'s agents `members`: `[algo]` with the team's table on top,
    /// checked; errors as (dotted key, message), the key where the value was set.
    fn team_learner(
        &self,
        team: &str,
        members: &[usize],
        spec: &EnvSpec,
    ) -> Result<Learner, (String, String)> {
        let a = &self.algo;
        let t = self.teams.get(team).cloned().unwrap_or_default();
        // a team's key where its table sets it, else [algo]'s
        let key = |set: bool, name: &str| {
            if set {
                format!("teams.{team}.{name}")
            } else {
                format!("algo.{name}")
            }
        };
        let lr = t.lr.unwrap_or(a.lr);
        if !(lr > 0.0 && lr.is_finite()) {
            return Err((
                key(t.lr.is_some(), "lr"),
                format!("{lr} must be a positive number"),
            ));
        }
        let ea_key = key(t.ea.is_some(), "ea");
        let ea = t.ea.unwrap_or_else(|| a.ea.clone());
        if a.updates_per_interval == 0 && ea.times == 0 {
            let m = format!("0 ordinary and 0 EA updates: team {team} would not train");
            return Err(("algo.updates_per_interval".into(), m));
        }
        if ea.times > 1000 {
            return Err((
                format!("{ea_key}.times"),
                format!("{} is more than 1000", ea.times),
            ));
        }
        let groups = self.ea_groups(&ea, members, spec, &ea_key)?;
        let per_key = key(t.per.is_some(), "per");
        let per = t.per.unwrap_or_else(|| a.per.clone());
        if let Err((k, m)) = per.check() {
            return Err((format!("{per_key}.{k}"), m));
        }
        let share = t.share_params.unwrap_or(a.share_params);
        // the team's homogeneous groups of two or more: where sharing applies
        let shared: Vec<Vec<usize>> = spec
            .groups
            .iter()
            .map(|g| {
                g.iter()
                    .copied()
                    .filter(|m| members.contains(m))
                    .collect::<Vec<_>>()
            })
            .filter(|g| g.len() > 1)
            .collect();
        if share.actor() && shared.is_empty() {
            let m = format!(
                "team {team} has no group of two or more interchangeable agents: there is \
                 nothing to share"
            );
            return Err((key(t.share_params.is_some(), "share_params"), m));
        }
        let kind = t.kind.unwrap_or(a.kind);
        kind.check_with(a)?;
        Ok(Learner {
            team: team.to_string(),
            kind,
            lr,
            ea,
            per,
            groups,
            share,
            shared,
            team_agents: members.to_vec(),
            homogeneous: spec.groups.clone(),
        })
    }

    /// The groups `ea`'s shuffles permute for a team of `members`: the scenario's (or `ea`'s
    /// own), only those inside the team with `own_team`; EA needs one of two or more.
    fn ea_groups(
        &self,
        ea: &EaConfig,
        members: &[usize],
        spec: &EnvSpec,
        ea_key: &str,
    ) -> Result<Groups, (String, String)> {
        let mut groups = ea.groups.clone().unwrap_or_else(|| spec.groups.clone());
        if ea.own_team {
            // groups outside the team stay fixed: split them into singletons
            groups = groups
                .into_iter()
                .flat_map(|g| {
                    if g.iter().all(|m| members.contains(m)) {
                        vec![g]
                    } else {
                        g.into_iter().map(|m| vec![m]).collect()
                    }
                })
                .collect();
        }
        let groups = Groups::new(groups, spec).map_err(|m| (format!("{ea_key}.groups"), m))?;
        if ea.times > 0 && !ea.include_identity && groups.n_permutations() < 2 {
            let hint = if self.env.scenario == ScenarioKind::Python {
                "; EA shuffles only agents declared interchangeable: name them with \
                 groups=[[...]] (env.python.groups)"
            } else {
                ""
            };
            let m =
                format!("no group has two members: there is no permutation to augment with{hint}");
            return Err((format!("{ea_key}.groups"), m));
        }
        Ok(groups)
    }
}

/// The replay buffer of `capacity` transitions must fit in this machine's memory.
pub(super) fn check_buffer_memory(spec: &EnvSpec, capacity: usize) -> Result<(), (String, String)> {
    let row_bytes = 4 * (2 * spec.total_obs() + spec.total_act() + 2 * spec.n_agents());
    let need = capacity as u128 * row_bytes as u128;
    let limit = memory_bytes();
    if need > limit as u128 {
        return Err((
            "algo.buffer_capacity".into(),
            format!(
                "{capacity} transitions need {:.1} GB for the replay buffer; this machine has {:.1} GB",
                need as f64 / 1e9,
                limit as f64 / 1e9
            ),
        ));
    }
    Ok(())
}

/// This machine's memory (MemTotal), or 2^40 bytes where it cannot be read.
fn memory_bytes() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(1 << 40, |kb| kb * 1024)
}
