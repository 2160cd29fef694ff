//! Alg. 3's bookkeeping as a pure state machine: poses in, tasks and assemblies out.
//!
//! State: `busy` per robot, C_goal (the plan's pairs, in order), C_exec (pairs being aligned)
//! and C_conn (connection pairs seen in the current poses, rebuilt every tick from the poses,
//! never remembered). Each tick:
//!
//! 1. C_conn ← every pair of connection points of two different robots within ε (knob facing
//!    hole); assemblies are the connected components of C_conn.
//! 2. A goal pair whose points are in C_conn is done, whether or not it was being executed:
//!    every newly touching pair counts, not only the tree edge being aligned. Its robots leave
//!    C_exec and become non-busy (Alg. 3's last loop). A done pair that falls apart is redone.
//! 3. Goal pairs start in C_goal order when neither robot is busy (Alg. 3). Two changes from the
//!    paper, both measured to matter (DESIGN.md): one side of the pair moves and the other holds
//!    still ("one robot at a time toward an assembly"), and at most `max_parallel` pairs execute
//!    at once (default 1), so a moving robot never meets another moving robot. The side that moves
//!    is the one that can: a lone pilot never moves (§VII-B); a single robot is preferred over an
//!    assembly, a smaller assembly over a larger one.
//! 4. The mover gets a `Dock` task toward its goal pose relative to its partner; the other members
//!    of its assembly `Follow` it (leader mimic); everyone else holds still.

use crate::assignment::Plan;
use puzzle_shared::goal::coincident_points;
use puzzle_shared::{BodyGeometry, ConnPair, Goal, Pose, RobotKind, Task};

/// Tuning of the schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduleSettings {
    /// ε of Alg. 3: two connection points closer than this are connected, metres (typical 0.002).
    pub epsilon_conn: f64,
    /// Pairs executed at the same time (1: one mover at a time).
    pub max_parallel: usize,
    /// Ticks a pair may execute before it is abandoned and retried later.
    pub pair_timeout_ticks: u64,
    /// Grow the goal only from anchored assemblies (the root's, or any holding a pilot, which
    /// cannot move on its own anyway), so no free-floating second assembly forms that would later
    /// have to move as a whole (assemblies turn poorly: their wheels fight each other).
    pub grow_from_root: bool,
    /// Ticks a robot that was in another's way spends moving aside.
    pub clear_ticks: u64,
    /// How far a robot in the way moves aside, metres.
    pub clear_distance: f64,
}

impl Default for ScheduleSettings {
    fn default() -> Self {
        Self {
            epsilon_conn: 0.002,
            max_parallel: 1,
            pair_timeout_ticks: 6_000,
            grow_from_root: true,
            clear_ticks: 1_500,
            clear_distance: 0.2,
        }
    }
}

/// A goal pair in C_exec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exec {
    /// Index into the plan's pairs.
    pub pair: usize,
    pub mover: usize,
    pub anchor: usize,
    pub started_tick: u64,
    /// Size of the mover's assembly when the pair started.
    pub mover_size: usize,
}

/// What the schedule decided for one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Directive {
    pub tasks: Vec<Task>,
    /// Assemblies (two or more coupled robots), members in ascending order.
    pub assemblies: Vec<Vec<usize>>,
    /// `assembly_of[r]`: index into `assemblies`, or `None` for a free robot.
    pub assembly_of: Vec<Option<usize>>,
    /// C_conn.
    pub conn: Vec<ConnPair>,
}

/// Alg. 3's state.
#[derive(Debug, Clone)]
pub struct Schedule {
    goal: Goal,
    /// Alg. 2's plan for every robot.
    full_plan: Plan,
    /// The plan being executed: the full plan, or the full plan without the slots of robots
    /// whose agent is not alive (re-grown over what is left).
    plan: Plan,
    /// Which robots have a live agent (the last set `update` was given).
    live: Vec<bool>,
    /// Which robots' slots the executed plan keeps.
    in_goal: Vec<bool>,
    /// Why the last re-plan could not keep every live robot, if it could not.
    replan_note: Option<String>,
    kinds: Vec<RobotKind>,
    body: BodyGeometry,
    settings: ScheduleSettings,
    busy: Vec<bool>,
    exec: Vec<Exec>,
    done: Vec<bool>,
    /// Pairs abandoned after a timeout are retried only after every other ready pair.
    retries: Vec<u32>,
    /// A pair whose corridors were blocked does not restart before this tick.
    blocked_until: Vec<u64>,
    /// Robots moving out of another's way: goal and the tick they stop.
    clearing: Vec<Option<([f64; 2], u64)>>,
}

impl Schedule {
    pub fn new(
        goal: Goal,
        plan: Plan,
        kinds: Vec<RobotKind>,
        body: BodyGeometry,
        settings: ScheduleSettings,
    ) -> Self {
        let n = kinds.len();
        let p = plan.pairs.len();
        Self {
            goal,
            full_plan: plan.clone(),
            plan,
            live: vec![true; n],
            in_goal: vec![true; n],
            replan_note: None,
            kinds,
            body,
            settings,
            busy: vec![false; n],
            exec: Vec::new(),
            done: vec![false; p],
            retries: vec![0; p],
            blocked_until: vec![0; p],
            clearing: vec![None; n],
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    pub fn executing(&self) -> &[Exec] {
        &self.exec
    }

    pub fn busy(&self) -> &[bool] {
        &self.busy
    }

    /// Goal pairs whose points are connected.
    pub fn pairs_done(&self) -> usize {
        self.done.iter().filter(|d| **d).count()
    }

    /// Every pair of the executed plan is connected: the goal is formed, or the goal without
    /// the robots in [`Schedule::left_out`].
    pub fn is_formed(&self) -> bool {
        self.done.iter().all(|d| *d)
    }

    /// The whole goal is formed, with every robot.
    pub fn is_complete(&self) -> bool {
        self.is_formed() && self.in_goal.iter().all(|k| *k)
    }

    /// Robots the executed plan leaves out: their agent is lost, or their slot is cut off from
    /// the root by a lost robot's slot.
    pub fn left_out(&self) -> Vec<usize> {
        (0..self.in_goal.len())
            .filter(|&r| !self.in_goal[r])
            .collect()
    }

    /// Why the last re-plan left out more than the lost robots, if it did.
    pub fn replan_note(&self) -> Option<&str> {
        self.replan_note.as_deref()
    }

    /// The robot whose slot a plan without the lost robots grows from: the full plan's root if
    /// it is alive; else a live pilot (it cannot move on its own); else the live robot of the
    /// largest assembly.
    fn reduced_root(&self, comp: &[usize]) -> Option<usize> {
        let n = self.live.len();
        let full_root = self.full_plan.robot_of[self.full_plan.root_slot];
        if self.live[full_root] {
            return Some(full_root);
        }
        let live = (0..n).filter(|&r| self.live[r]);
        live.clone()
            .find(|&r| self.kinds[r] == RobotKind::Pilot)
            .or_else(|| live.max_by_key(|&r| (comp_size(comp, comp[r]), std::cmp::Reverse(r))))
    }

    /// Re-plans for the current live set: pairs executing stop (their robots are free again)
    /// and the goal pairs are re-grown over the slots that remain.
    fn replan(&mut self, comp: &[usize]) {
        let n = self.live.len();
        self.exec.clear();
        self.busy = vec![false; n];
        self.replan_note = None;
        let lost: Vec<bool> = self.live.iter().map(|l| !l).collect();
        if !lost.iter().any(|l| *l) {
            self.plan = self.full_plan.clone();
            self.in_goal = vec![true; n];
        } else {
            let reduced = self.reduced_root(comp).map(|root| {
                self.full_plan
                    .without(&self.goal, &self.body, &lost, root)
                    .map_err(|e| e.to_string())
            });
            match reduced {
                Some(Ok((plan, kept))) => {
                    self.in_goal = vec![false; n];
                    for s in kept {
                        self.in_goal[plan.robot_of[s]] = true;
                    }
                    if (0..n).any(|r| self.live[r] && !self.in_goal[r]) {
                        self.replan_note = Some(
                            "a lost robot's slot cuts the rest of the goal in two; the part \
                             holding the root forms"
                                .into(),
                        );
                    }
                    self.plan = plan;
                }
                Some(Err(e)) => {
                    self.replan_note = Some(format!("no goal without the lost robots: {e}"));
                    self.in_goal = vec![false; n];
                    self.plan = Plan {
                        pairs: Vec::new(),
                        ..self.full_plan.clone()
                    };
                }
                None => {
                    self.replan_note = Some("no robot is alive".into());
                    self.in_goal = vec![false; n];
                    self.plan = Plan {
                        pairs: Vec::new(),
                        ..self.full_plan.clone()
                    };
                }
            }
        }
        let p = self.plan.pairs.len();
        self.done = vec![false; p];
        self.retries = vec![0; p];
        self.blocked_until = vec![0; p];
    }

    /// The robots of goal pair `k` as (robot at slot_a, robot at slot_b).
    pub fn pair_robots(&self, k: usize) -> (usize, usize) {
        let p = &self.plan.pairs[k];
        (self.plan.robot_of[p.slot_a], self.plan.robot_of[p.slot_b])
    }

    /// The robot at the root slot, where the goal grows from.
    pub fn root_robot(&self) -> usize {
        self.plan.robot_of[self.plan.root_slot]
    }

    /// One tick of Alg. 3 on the current poses (scenario order). `blocked` lists the movers that
    /// found both corridors of their pair blocked last tick, with the robots in the way; `live`
    /// says which robots have a live agent (a change re-plans the goal without the lost ones,
    /// or with the ones that came back).
    pub fn update(
        &mut self,
        poses: &[Pose],
        tick: u64,
        blocked: &[(usize, Vec<usize>)],
        live: &[bool],
    ) -> Directive {
        let n = poses.len();
        let conn = detect_connections(poses, &self.body, self.settings.epsilon_conn);
        let comp = components(n, &conn);
        if live.len() == n && live != self.live.as_slice() {
            self.live = live.to_vec();
            self.replan(&comp);
        }
        let root = self.root_robot();

        // A blocked mover gives up its pair for a while; free robots in its way move aside.
        for (mover, blockers) in blocked {
            let Some(pos) = self.exec.iter().position(|e| e.mover == *mover) else {
                continue;
            };
            let e = self.exec.remove(pos);
            self.busy[e.mover] = false;
            self.busy[e.anchor] = false;
            self.retries[e.pair] += 1;
            self.blocked_until[e.pair] = tick + 300;
            let centre = component_centre(poses, &comp, comp[root]);
            for &b in blockers {
                let free = comp_size(&comp, comp[b]) == 1
                    && self.live[b]
                    && !self.busy[b]
                    && b != root
                    && self.kinds[b] == RobotKind::NonPilot;
                if free && self.clearing[b].is_none() {
                    let away = poses[b].position() - centre;
                    let away = if away.norm() > 1e-9 {
                        away.normalize()
                    } else {
                        puzzle_shared::Vec2::new(1.0, 0.0)
                    };
                    let goal = poses[b].position() + away * self.settings.clear_distance;
                    self.clearing[b] = Some(([goal.x, goal.y], tick + self.settings.clear_ticks));
                }
            }
        }
        for (r, c) in self.clearing.iter_mut().enumerate() {
            if c.is_some_and(|(_, until)| tick >= until) || !self.live[r] {
                *c = None;
            }
        }

        // Completion (and un-completion when a pair falls apart).
        for k in 0..self.plan.pairs.len() {
            let (ra, rb) = self.pair_robots(k);
            let p = self.plan.pairs[k];
            self.done[k] = conn.iter().any(|c| {
                (c.a == ra && c.point_a == p.point_a && c.b == rb && c.point_b == p.point_b)
                    || (c.a == rb && c.point_a == p.point_b && c.b == ra && c.point_b == p.point_a)
            });
        }
        let done = &self.done;
        let busy = &mut self.busy;
        let timeout = self.settings.pair_timeout_ticks;
        let retries = &mut self.retries;
        self.exec.retain(|e| {
            let finished = done[e.pair];
            // The mover coupled to something other than its partner on the way: docking cannot
            // finish this pair any more, and driving on would drag the new assembly along.
            let derailed =
                comp[e.mover] == comp[e.anchor] || comp_size(&comp, comp[e.mover]) != e.mover_size;
            let timed_out = tick.saturating_sub(e.started_tick) > timeout || derailed;
            if timed_out && !finished {
                retries[e.pair] += 1;
            }
            if finished || timed_out {
                busy[e.mover] = false;
                busy[e.anchor] = false;
                false
            } else {
                true
            }
        });

        // Start ready pairs in C_goal order; pairs that timed out go after the others, and a pair
        // that would move a whole assembly only when no single robot can move.
        // Anchored: holding the root, a pilot, or a robot without a live agent (none of which
        // moves).
        let anchored: Vec<bool> = (0..n)
            .map(|c| {
                (0..n).any(|r| {
                    comp[r] == c
                        && (r == root || self.kinds[r] == RobotKind::Pilot || !self.live[r])
                })
            })
            .collect();
        let mut order: Vec<(usize, bool)> = (0..self.plan.pairs.len())
            .flat_map(|k| [(k, false), (k, true)])
            .collect();
        order.sort_by_key(|&(k, assembly)| (assembly, self.retries[k]));
        for (k, assembly_ok) in order {
            if self.exec.len() >= self.settings.max_parallel {
                break;
            }
            if self.done[k] || self.exec.iter().any(|e| e.pair == k) || tick < self.blocked_until[k]
            {
                continue;
            }
            let (ra, rb) = self.pair_robots(k);
            if self.busy[ra]
                || self.busy[rb]
                || comp[ra] == comp[rb]
                || self.clearing[ra].is_some()
                || self.clearing[rb].is_some()
            {
                continue;
            }
            if self.settings.grow_from_root && !anchored[comp[ra]] && !anchored[comp[rb]] {
                continue;
            }
            let Some((mover, anchor)) = self.choose_mover(ra, rb, &comp) else {
                continue;
            };
            if !assembly_ok && comp_size(&comp, comp[mover]) > 1 {
                continue;
            }
            self.exec.push(Exec {
                pair: k,
                mover,
                anchor,
                started_tick: tick,
                mover_size: comp_size(&comp, comp[mover]),
            });
            self.busy[ra] = true;
            self.busy[rb] = true;
        }

        // Tasks.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut group_of_comp = vec![usize::MAX; n];
        let mut assembly_of = vec![None; n];
        for r in 0..n {
            if comp_size(&comp, comp[r]) >= 2 {
                if group_of_comp[comp[r]] == usize::MAX {
                    group_of_comp[comp[r]] = groups.len();
                    groups.push(Vec::new());
                }
                groups[group_of_comp[comp[r]]].push(r);
                assembly_of[r] = Some(group_of_comp[comp[r]]);
            }
        }
        let mut tasks: Vec<Task> = (0..n)
            .map(|r| match (assembly_of[r], self.clearing[r]) {
                (Some(_), _) => Task::Hold,
                (None, Some((goal, _))) if !self.busy[r] => Task::Clear { goal },
                (None, _) => Task::Idle,
            })
            .collect();
        for e in &self.exec {
            let p = self.plan.pairs[e.pair];
            let (ra, _) = self.pair_robots(e.pair);
            let (mover_slot, mover_point, anchor_slot, anchor_point) = if e.mover == ra {
                (p.slot_a, p.point_a, p.slot_b, p.point_b)
            } else {
                (p.slot_b, p.point_b, p.slot_a, p.point_a)
            };
            let relative = self.goal.poses[anchor_slot].relative(&self.goal.poses[mover_slot]);
            tasks[e.mover] = Task::Dock {
                pair: e.pair,
                partner: e.anchor,
                my_point: mover_point,
                partner_point: anchor_point,
                relative,
            };
            if let Some(g) = assembly_of[e.mover] {
                for &m in &groups[g] {
                    if m != e.mover {
                        tasks[m] = Task::Follow { leader: e.mover };
                    }
                }
            }
        }
        Directive {
            tasks,
            assemblies: groups,
            assembly_of,
            conn,
        }
    }

    /// Which side of a pair moves: the side that contains a non-pilot and no robot without a
    /// live agent (its wheels would not follow); a single robot before an assembly; the smaller
    /// assembly before the larger; the robot farther from the root last.
    fn choose_mover(&self, ra: usize, rb: usize, comp: &[usize]) -> Option<(usize, usize)> {
        let n = self.kinds.len();
        let movable = |r: usize| {
            (0..n).any(|m| comp[m] == comp[r] && self.kinds[m] == RobotKind::NonPilot)
                && (0..n).all(|m| comp[m] != comp[r] || self.live[m])
        };
        let size = |r: usize| comp_size(comp, comp[r]);
        match (movable(ra), movable(rb)) {
            (false, false) => None,
            (true, false) => Some((ra, rb)),
            (false, true) => Some((rb, ra)),
            (true, true) => {
                if size(ra) < size(rb) {
                    Some((ra, rb))
                } else {
                    Some((rb, ra))
                }
            }
        }
    }
}

fn component_centre(poses: &[Pose], comp: &[usize], c: usize) -> puzzle_shared::Vec2 {
    let members: Vec<_> = (0..poses.len()).filter(|&r| comp[r] == c).collect();
    members.iter().fold(puzzle_shared::Vec2::zeros(), |a, &r| {
        a + poses[r].position()
    }) / members.len().max(1) as f64
}

fn comp_size(comp: &[usize], c: usize) -> usize {
    comp.iter().filter(|&&x| x == c).count()
}

/// C_conn from poses: every knob–hole pair of two robots within `eps` of each other.
pub fn detect_connections(poses: &[Pose], body: &BodyGeometry, eps: f64) -> Vec<ConnPair> {
    let reach = 2.0 * body.circumradius() + eps;
    let mut out = Vec::new();
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            if poses[a].distance(&poses[b]) > reach {
                continue;
            }
            for (pa, pb, _) in coincident_points(body, &poses[a], &poses[b], eps) {
                out.push(ConnPair {
                    a,
                    point_a: pa,
                    b,
                    point_b: pb,
                });
            }
        }
    }
    out
}

/// Connected components of the coupling graph: `comp[r]` is the smallest robot index of r's component.
pub fn components(n: usize, conn: &[ConnPair]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        let mut y = x;
        while p[y] != r {
            let next = p[y];
            p[y] = r;
            y = next;
        }
        r
    }
    for c in conn {
        let (ra, rb) = (find(&mut parent, c.a), find(&mut parent, c.b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            parent[hi] = lo;
        }
    }
    (0..n).map(|r| find(&mut parent, r)).collect()
}
