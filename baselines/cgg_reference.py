"""CGG's route as the reference computes it: ``cyclic()`` of patrolling_sim's ``algorithms.cpp``.

A port of the reference's route construction (davidbsp/patrolling_sim ``src/algorithms.cpp``;
docs/baselines.md "CGG's route as the reference computes it" cites each step's lines), with
glibc's ``rand()`` (:class:`baselines.crand.GlibcRand`), so the route is the reference's
route, entry for entry.  The steps, each as the reference runs them:

1. ``UHC``: from every vertex v in id order, a walk reseeded with ``srand(1000)`` that moves to
   ``rand() % k``-th of the k neighbours (file order) not yet on the walk; a walk through all
   vertices is a Hamiltonian path, a cycle when its ends are neighbours (the search stops at
   the first cycle; otherwise the last path found is kept).
2. Without a Hamiltonian path, ``procurar_ciclo``: from every vertex of degree > 1 a randomized
   walk over arcs not yet used (leaf arcs closed), backtracking when stuck, until it can close
   at its origin; a neighbour with 4 or more free arcs is taken before any random choice.  The
   costliest cycle (edge costs in pixels) is kept; after each success the same origin is
   retried with the seeds 2000, 3000, 4000 while they keep succeeding.  And
   ``caminho_apartir_vizinhos_unicos``: between every pair of degree-1 vertices the same walk
   from one to the other (``longest_path``, ``srand(1000)``); the costliest path is kept.  The
   cycle is the main route when it has at least ``dimension / 2`` entries, else the path.
3. ``computar_caminho_de_ida``: walking the main route, every unused arc not on it starts a
   detour of at most ``num_arcos`` new edges that returns to the route (preferring the
   neighbour with the fewest free arcs); ``num_arcos`` is found by the reference's bisection
   between 1 and a growing upper bound.
4. A path (Hamiltonian or longest) becomes out-and-back; a cycle is closed.

Degrees and neighbour order are the ``.graph`` file's (``meta["file_neighbors"]``, repeated
neighbours included), id order for graphs without a file; costs are the file's pixel costs
(``graph.native_cost``, rounded: the reference reads them as unsigned integers).

Where the reference reads memory it never wrote (it does not on the patrolling_sim maps), this
port raises :class:`ReferenceRouteUndefined`: the reference's route is then undefined.
"""

from __future__ import annotations

from collections.abc import Sequence

from baselines.crand import GlibcRand

__all__ = ["ReferenceRouteUndefined", "reference_plan", "reference_route"]

_SEED = 1000
#: Steps one randomized walk (``procurar_ciclo``, ``longest_path``) or one detour pass may take
#: before the port gives up: the reference's loops do not always end (on some graphs the walk
#: frees and re-takes the same arcs forever); on the patrolling_sim maps the longest takes
#: under 3,000 (broughton; docs/baselines.md "CGG's route as the reference computes it").
STEP_LIMIT = 100_000


class ReferenceRouteUndefined(ValueError):
    """The reference's ``cyclic()`` has no defined result on this graph."""


class _Web:
    """The reference's ``vertex_web``: neighbour lists, arc costs and per-arc visited flags."""

    def __init__(self, nbrs: Sequence[Sequence[int]], cost: Sequence[Sequence[int]]) -> None:
        self.nb = [list(r) for r in nbrs]
        self.cost = [list(r) for r in cost]
        self.vis = [[False] * len(r) for r in self.nb]

    def clear(self) -> None:
        for row in self.vis:
            for j in range(len(row)):
                row[j] = False

    def deg(self, v: int) -> int:
        return len(self.nb[v])

    def free(self, v: int) -> int:
        """``devolve_vizinhos_nao_visitados``: v's arcs not yet visited."""
        return self.vis[v].count(False)

    def mark_back(self, u: int, v: int, value: bool) -> None:
        """Set the first arc v -> u (the reciprocal of u -> v) to ``value``."""
        for k, w in enumerate(self.nb[v]):
            if w == u:
                self.vis[v][k] = value
                return

    def path_cost(self, path: Sequence[int]) -> int:
        """Summed cost of the first-listed arc of every step."""
        c = 0
        for a, b in zip(path, path[1:], strict=False):
            for k, w in enumerate(self.nb[a]):
                if w == b:
                    c += self.cost[a][k]
                    break
        return c


def _uhc(web: _Web, v1: int, rng: GlibcRand, m: int) -> list[int] | None:
    """``UHC``: one randomized walk from v1 that never revisits; None when it gets stuck."""
    rng.srand(_SEED)
    walk = [v1]
    on = {v1}
    p = v1
    while len(walk) < m:
        cand = [w for w in web.nb[p] if w not in on]
        if not cand:
            return None
        v = cand[rng.rand() % len(cand)]
        walk.append(v)
        on.add(v)
        p = v
    return walk


def _drop(viz: list[int], x: int) -> None:
    """The reference's removal loop: deletes x, skipping the entry shifted into its place."""
    i = 0
    while i < len(viz):
        if viz[i] == x:
            del viz[i]
        i += 1


def _step(web: _Web, cp: list[int], last: int, viz: list[int], rng: GlibcRand) -> None:
    """The random step of ``procurar_ciclo`` / ``longest_path``: the last listed neighbour
    with at least 4 free arcs, else ``viz[rand() % k]``; its arcs to ``last`` become used."""
    four = -1
    for w in viz:
        if web.free(w) >= 4:
            four = w
    nxt = viz[rng.rand() % len(viz)] if four == -1 else four
    for r, w in enumerate(web.nb[last]):
        if w == nxt:
            web.vis[last][r] = True
            web.mark_back(last, nxt, True)
    cp.append(nxt)


def _back_off(web: _Web, cp: list[int], last: int) -> None:
    """Stuck at ``last``: free its arcs to vertices of degree > 1 not on the walk, drop it."""
    for i, w in enumerate(web.nb[last]):
        if web.deg(w) > 1 and w not in cp:
            web.vis[last][i] = False
            web.mark_back(last, w, False)
    cp.pop()


def _close_leaves(web: _Web, leaves: Sequence[int], keep: Sequence[int] = ()) -> None:
    """Mark every leaf's arc (both directions) used, except the leaves in ``keep`` (freed)."""
    for v in leaves:
        val = v not in keep
        web.vis[v][0] = val
        web.mark_back(v, web.nb[v][0], val)


def _walk_to(web: _Web, origin: int, dest: int, rng: GlibcRand, closing: bool) -> list[int] | None:
    """The walk of ``procurar_ciclo`` (``closing``: back to origin) and ``longest_path``
    (to ``dest``); None when it backs off to its start."""
    cp = [origin]
    found_dest = False  # "encontra_destino": set by a back-off, cleared by a random step
    last = -1
    steps = 0
    while (last != origin or len(cp) > 1) if closing else last != dest:
        steps += 1
        if steps > STEP_LIMIT:
            raise ReferenceRouteUndefined(
                f"the reference's walk from {origin} does not end (more than {STEP_LIMIT} steps)"
            )
        last = cp[-1]
        viz = [w for i, w in enumerate(web.nb[last]) if not web.vis[last][i]]
        if not viz:
            found_dest = True
            if len(cp) <= 1:
                return None
            _back_off(web, cp, last)
            continue
        if dest in viz:
            if found_dest or len(viz) == 1:
                cp.append(dest)
                return cp
            _drop(viz, dest)
        found_dest = False
        _step(web, cp, last, viz, rng)
    return None


def _best_cycle(web: _Web, rng: GlibcRand, m: int) -> list[int] | None:
    """``procurar_ciclo``: the costliest closed walk found (None: none)."""
    starts = [v for v in range(m) if web.deg(v) > 1]
    leaves = [v for v in range(m) if web.deg(v) == 1]
    best, best_cost = None, 0
    found, count, seed = False, 0, _SEED
    n = 0
    while n < len(starts) + 1:
        if found and count < 3:  # retry the same origin with the next seed
            count += 1
            seed += 1000
            n -= 1
        else:
            count, seed = 0, _SEED
            if n == len(starts):
                break
        found = False
        rng.srand(seed)
        web.clear()
        _close_leaves(web, leaves)
        origin = starts[n]
        cp = _walk_to(web, origin, origin, rng, closing=True)
        if cp is not None:
            c = web.path_cost(cp)
            if c > best_cost:
                best, best_cost = cp, c
            found = True
        n += 1
    return best


def _best_leaf_path(web: _Web, rng: GlibcRand, m: int) -> list[int] | None:
    """``caminho_apartir_vizinhos_unicos``: the costliest leaf-to-leaf walk (None: fewer than
    two leaves, or none found)."""
    leaves = [v for v in range(m) if web.deg(v) == 1]
    if len(leaves) <= 1:
        return None
    best, best_cost = None, 0
    for i, a in enumerate(leaves):
        for b in leaves[i + 1 :]:
            web.clear()
            _close_leaves(web, leaves, keep=(a, b))
            rng.srand(_SEED)
            cp = _walk_to(web, a, b, rng, closing=False)
            if cp is not None:
                c = web.path_cost(cp)
                if c > best_cost:
                    best, best_cost = cp, c
    return best


def _on_main(a: int, b: int, main: Sequence[int]) -> bool:
    """``verificar_arco_cp``: a and b are consecutive somewhere on the main route."""
    last = len(main) - 1
    for i, x in enumerate(main):
        if x == a and ((i > 0 and main[i - 1] == b) or (i < last and main[i + 1] == b)):
            return True
    return False


def _outward(web: _Web, main: list[int], num_arcos: int) -> tuple[list[int], bool]:
    """``computar_caminho_de_ida``: the main route with detours of at most ``num_arcos`` new
    edges; and whether every arc ended up visited (``check_visited``)."""
    nb, vis = web.nb, web.vis
    m = len(nb)
    in_main = set(main)
    n_cp = len(main)
    ida = [main[0]]
    desvio = [-1] * (5 * m + 1)
    regresso = [-1] * (m + 1)
    lista = [-1] * 8  # the reference's lista_viz[8], kept across detours of one call
    idx_cp = 0
    idx_viz_cp = -1
    idx_reg = -1
    steps = 0

    def ub(what: str) -> ReferenceRouteUndefined:
        return ReferenceRouteUndefined(f"the reference's detour search {what}")

    while idx_cp < n_cp:
        steps += 1
        if steps > STEP_LIMIT:
            raise ub(f"does not end (more than {STEP_LIMIT} steps)")
        if idx_cp + 1 >= n_cp:
            raise ub("reads past the main route")
        nxt_main = main[idx_cp + 1]
        prox = nxt_main
        ult = main[idx_cp]
        j = 0
        while j < len(nb[ult]):
            w = nb[ult][j]
            if not vis[ult][j] and not _on_main(ult, w, main):
                prox = w
                break
            if w == nxt_main:
                idx_viz_cp = j
            j += 1
        if prox == nxt_main:  # stay on the main route
            tgt = nb[ult][idx_viz_cp]
            for i, w in enumerate(nb[ult]):
                if w == tgt and not vis[ult][i]:
                    vis[ult][i] = True
            for i, w in enumerate(nb[tgt]):
                if w == ult and not vis[tgt][i]:
                    vis[tgt][i] = True
            ida.append(prox)
            idx_cp += 1
            if prox == main[n_cp - 1]:
                break
            continue
        # a detour from ult through prox = nb[ult][j]
        arcs = 0
        no_ant = ult
        desvio[0] = ult
        i_desvio, i_reg = 1, 0
        sai = False
        back_to_cp = prox in in_main
        if back_to_cp:
            sai = True
        while arcs < num_arcos:
            steps += 1
            if steps > STEP_LIMIT:
                raise ub(f"does not end (more than {STEP_LIMIT} steps)")
            direct = False
            marked = False
            for i, w in enumerate(nb[prox]):
                if w == no_ant and not vis[prox][i]:
                    vis[prox][i] = True
                    marked = True
                if w == ult:
                    direct = True
                    idx_reg = i
            if marked:
                if j >= len(nb[no_ant]):
                    raise ub("indexes past a neighbour list")
                tgt = nb[no_ant][j]
                for i, w in enumerate(nb[no_ant]):
                    if w == tgt and not vis[no_ant][i]:
                        vis[no_ant][i] = True
            desvio[i_desvio] = prox
            if prox in desvio[: max(i_desvio - 1, 0)]:  # already on the detour
                if i_reg == 0:
                    raise ub("reads before its return list")
                if regresso[i_reg - 1] not in nb[prox]:
                    regresso[i_reg] = no_ant
                    i_reg += 1
            else:
                regresso[i_reg] = no_ant
                i_reg += 1
                arcs += 1
            i_desvio += 1
            if back_to_cp:  # force the way back to the previous vertex
                if i_reg == 0:
                    raise ub("reads before its return list")
                desvio[i_desvio] = regresso[i_reg - 1]
                i_desvio += 1
                i_reg -= 1
                no_ant, prox = prox, no_ant
            back_to_cp = False
            if arcs >= num_arcos:
                if direct and i_reg > 0:  # close the detour by the direct arc to ult
                    vis[prox][idx_reg] = True
                    for i, w in enumerate(nb[ult]):
                        if w == prox:
                            vis[ult][i] = True
                    desvio[i_desvio] = ult
                    i_desvio += 1
                    break
                sai = True
            else:
                i_list = 0
                for i, w in enumerate(nb[prox]):
                    if not vis[prox][i] and not _on_main(prox, w, main):
                        lista[i_list] = w
                        i_list += 1
                i = 0
                while i_list > 1:  # drop candidates on the main route (the reference's loop)
                    if i >= len(lista):
                        raise ub("reads past its candidate list")
                    if lista[i] in in_main:
                        for q in range(i, i_list - 1):
                            lista[q] = lista[q + 1]
                        i_list -= 1
                    i += 1
                    if i == i_list:
                        break
                if i_list == 1 and lista[0] in in_main:
                    back_to_cp = True
                if i_list <= 0:  # dead end: walk back to a vertex with free arcs
                    i = i_reg - 1
                    while i >= 0:
                        if web.free(regresso[i]) > 0:
                            break
                        desvio[i_desvio] = regresso[i]
                        i_desvio += 1
                        i_reg -= 1
                        i -= 1
                    if i <= 0:
                        sai = True
                    else:
                        for q in range(i_desvio):
                            if desvio[q] == regresso[i]:
                                prox, no_ant = desvio[q], desvio[q + 1]
                                break
                        else:
                            raise ub("finds no vertex to resume from")
                        j = q
                        i_reg = i
                else:
                    if i_list == 1:
                        chosen = lista[0]
                    else:
                        chosen, low = -1, None
                        for q in range(i_list):
                            f = web.free(lista[q])
                            if low is None or f < low:
                                chosen, low = lista[q], f
                    j = 0
                    while j < len(nb[prox]):
                        if nb[prox][j] == chosen and not vis[prox][j]:
                            break
                        j += 1
                    no_ant, prox = prox, chosen
            if sai:
                for i in range(i_reg - 1, -1, -1):
                    desvio[i_desvio] = regresso[i]
                    i_desvio += 1
                break
        ida.extend(desvio[1:i_desvio])
    done = all(all(row) for row in vis)
    return ida, done


def reference_route(graph) -> list[int]:
    """The reference's CGG route of ``graph`` (a PatrolGraph): a closed vertex list
    (``route[0] == route[-1]``), before the per-robot shift to its start vertex."""
    return reference_plan(graph)[0]


def reference_plan(graph) -> tuple[list[int], str, list[int], int]:
    """``(route, kind, main, k)``: the reference's route (:func:`reference_route`), the main
    route's kind ("hamiltonian_cycle", "hamiltonian_path", "cycle" or "path"), the main route
    before detours and the detour bound ``num_arcos`` it ended with (0 without detours).

    Raises :class:`ReferenceRouteUndefined` where the reference's result is undefined (no
    Hamiltonian path, no cycle of at least m / 2 entries and fewer than two leaves; or a read
    of memory the reference never wrote)."""
    m = graph.n_vertices
    file_nbrs = graph.meta.get("file_neighbors") if isinstance(graph.meta, dict) else None
    nbrs = [list(r) for r in (file_nbrs if file_nbrs is not None else graph.neighbors)]
    native = graph.native_cost
    cost = [[int(round(float(native[u, w]))) for w in row] for u, row in enumerate(nbrs)]
    web = _Web(nbrs, cost)
    rng = GlibcRand(_SEED)
    main: list[int] | None = None
    ham = cycle = False
    for v in range(m):
        walk = _uhc(web, v, rng, m)
        if walk is None:
            continue
        ham = True
        main = walk
        if walk[-1] in web.nb[walk[0]]:
            main = [*walk, walk[0]]
            cycle = True
            break
    if ham:
        kind = "hamiltonian_cycle" if cycle else "hamiltonian_path"
        return _closed(main, cycle), kind, list(main), 0
    cyc = _best_cycle(web, rng, m)
    web.clear()
    main = _best_leaf_path(web, rng, m)
    kind = "path"
    if cyc is not None and len(cyc) >= m // 2:
        main, cycle, kind = cyc, True, "cycle"
    if main is None:
        raise ReferenceRouteUndefined(
            f"{graph.name}: the reference's cyclic() has no route here (no Hamiltonian "
            f"path, no cycle of >= {m // 2} entries, no leaf-to-leaf path)"
        )
    try:
        ida, k = _detours(web, main)
    except IndexError:  # the C arrays (desvio[5m], regresso[m]) would overflow here
        raise ReferenceRouteUndefined(
            f"{graph.name}: the reference's detour search writes past its arrays"
        ) from None
    return _closed(ida, cycle), kind, list(main), k


def _closed(walk: list[int], cycle: bool) -> list[int]:
    """The final route: a cycle as it is, a path out and back."""
    return [int(v) for v in (walk if cycle else walk + walk[-2::-1])]


def _detours(web: _Web, main: list[int]) -> tuple[list[int], int]:
    """The reference's search for ``num_arcos`` (``cyclic``): try 1; else grow an upper bound
    by half the main route's length until it works (at most 100 times), then bisect.  The
    outward walk of the last try and its ``num_arcos``."""
    n_main = len(main)
    lo, hi = 1, n_main
    web.clear()
    k = lo
    ida, ok = _outward(web, main, k)
    if ok:
        return ida, k
    tries, grew, trouble = 1.0, 0, False
    ok = False
    while not ok:  # an upper bound that works
        web.clear()
        k = hi
        ida, ok = _outward(web, main, k)
        tries += 0.5
        if not ok:
            lo, hi = hi, int(tries * n_main)
            grew += 1
        if grew == 100:
            ok, hi, trouble = True, n_main, True
    if trouble:
        return ida, k
    k = (lo + hi) // 2 + (lo + hi) % 2
    while True:  # the reference's bisection
        web.clear()
        ida, ok = _outward(web, main, k)
        if ok:
            hi = k
            if hi - 1 == lo:
                return ida, k
            k = (lo + hi) // 2 + (lo + hi) % 2
        else:
            lo = k
            if hi - 1 == lo:
                k += 1
            else:
                k = (lo + hi) // 2 + (lo + hi) % 2
