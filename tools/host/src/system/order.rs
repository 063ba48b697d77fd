//! The order of the components (Gauss–Seidel step order and initialization order) and the
//! cycle search of the algebraic-loop check.

/// Topological order of `n` nodes with edges (from, to): a node after its predecessors; a
/// cycle is broken at its first node in index order (`allowed` limits the nodes).
fn topological(n: usize, edges: &[(usize, usize)], allowed: &[bool]) -> Vec<usize> {
    let mut placed = vec![false; n];
    let mut order = Vec::new();
    let remaining = |placed: &[bool]| (0..n).filter(|&i| allowed[i] && !placed[i]).collect::<Vec<_>>();
    loop {
        let rest = remaining(&placed);
        if rest.is_empty() {
            return order;
        }
        let ready = rest
            .iter()
            .copied()
            .find(|&i| edges.iter().all(|&(a, b)| b != i || a == i || !allowed[a] || placed[a]));
        let pick = ready.unwrap_or(rest[0]);
        placed[pick] = true;
        order.push(pick);
    }
}

/// (step order, initialization order) of the components, from the component-level edges.
pub fn orders(n: usize, edges: &[(usize, usize)]) -> (Vec<usize>, Vec<usize>) {
    let has_input: Vec<bool> = (0..n).map(|i| edges.iter().any(|&(a, b)| b == i && a != i)).collect();
    let sources: Vec<usize> = (0..n).filter(|&i| !has_input[i]).collect();
    let mut step = topological(n, edges, &has_input);
    step.extend(sources);
    let init = topological(n, edges, &vec![true; n]);
    (step, init)
}

/// A cycle in a directed graph, if any (as a list of nodes).
pub fn find_cycle(n: usize, edges: &[(usize, usize)]) -> Option<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a].push(b);
    }
    // 0 = new, 1 = on the stack, 2 = done
    let mut state = vec![0u8; n];
    let mut parent = vec![usize::MAX; n];
    for root in 0..n {
        if state[root] != 0 {
            continue;
        }
        let mut stack = vec![(root, 0usize)];
        state[root] = 1;
        while let Some(&mut (v, ref mut i)) = stack.last_mut() {
            if *i < adj[v].len() {
                let w = adj[v][*i];
                *i += 1;
                if state[w] == 1 {
                    let mut cycle = vec![w];
                    let mut x = v;
                    while x != w {
                        cycle.push(x);
                        x = parent[x];
                    }
                    cycle.reverse();
                    return Some(cycle);
                }
                if state[w] == 0 {
                    state[w] = 1;
                    parent[w] = v;
                    stack.push((w, 0));
                }
            } else {
                state[v] = 2;
                stack.pop();
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_step_last_and_cycles_break_in_element_order() {
        // 0 trajectory -> 1 controller <-> 2 arm
        let edges = [(0, 1), (2, 1), (1, 2)];
        let (step, init) = orders(3, &edges);
        assert_eq!(step, [1, 2, 0]);
        assert_eq!(init, [0, 1, 2]);
        // arm listed before the controller: the cycle breaks at the arm
        let edges = [(0, 2), (1, 2), (2, 1)];
        assert_eq!(orders(3, &edges).0, [1, 2, 0]);
        // a chain: topological
        assert_eq!(orders(3, &[(2, 1), (1, 0)]).0, [1, 0, 2]);
    }

    #[test]
    fn cycles_are_found() {
        assert_eq!(find_cycle(3, &[(0, 1), (1, 2)]), None);
        let c = find_cycle(4, &[(0, 1), (1, 2), (2, 3), (3, 1)]).unwrap();
        assert_eq!(c.len(), 3);
        assert!(c.contains(&1) && c.contains(&2) && c.contains(&3));
    }
}
