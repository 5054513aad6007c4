"""The lines ``train melcnn``, ``eval melcnn`` and ``demo`` print: every accuracy with its split and selection rule."""
from __future__ import annotations


def _fig(m: dict) -> str:
    lo, hi = m.get("accuracy_ci95") or (None, None)
    ci = f" [{lo:.3f}, {hi:.3f}]" if lo is not None else ""
    return (f"accuracy {m['accuracy']:.3f}{ci}, balanced accuracy {m['balanced_accuracy']:.3f}, "
            f"macro-F1 {m['macro_f1']:.3f} ({m['n']} windows)")


def _chance(c: dict, side: str) -> str:
    maj = c["majority"]
    return (f"chance, {side}: majority class '{maj['class']}' accuracy {maj['accuracy']:.3f} "
            f"(balanced {maj['balanced_accuracy']:.3f}); uniform guess {c['uniform']['accuracy']:.3f}")


def train_lines(m: dict) -> list[str]:
    """What a finished ``train_melcnn`` (its metrics dict) prints."""
    cnn, lin = m["cnn"], m.get("linear")
    sel, last = cnn["selected"], cnn["last_epoch"]
    lines = [f"split: {m['split']['description']}",
             f"Mel-CNN, test, checkpoint of epoch {sel['epoch']} ({sel['rule']}): {_fig(sel['test'])}",
             f"Mel-CNN, test, last epoch ({last['epoch']}{', stopped early' if m.get('stopped_early') else ''}): "
             f"{_fig(last['test'])}"]
    if lin:
        lines.append(f"linear baseline (logistic regression on log-Mel band mean+std, {lin['rule']}), test: "
                     f"{_fig(lin['test'])}")
    lines.append(_chance(m["chance"], "test"))
    v_cnn = sel["val"]["balanced_accuracy"]
    if m["shipped"] == "linear":
        lines.append(f"the Mel-CNN does not beat the linear baseline on validation (balanced accuracy "
                     f"{v_cnn:.3f} vs {lin['val']['balanced_accuracy']:.3f}): the run ships the linear baseline")
    elif lin:
        lines.append(f"shipped: the Mel-CNN (validation balanced accuracy {v_cnn:.3f} vs linear "
                     f"{lin['val']['balanced_accuracy']:.3f})")
    return lines


def eval_lines(m: dict) -> list[str]:
    """What ``evaluate_melcnn`` (its metrics dict) prints."""
    side = "all windows" if m["evaluated_on"] == "all" else "test"
    lines = [f"evaluated on: {m['split']['description']}",
             f"shipped model ({'Mel-CNN' if m['shipped'] == 'cnn' else 'linear baseline'}), {side}: {_fig(m)}"]
    for name, r in m.get("models", {}).items():
        what = "Mel-CNN checkpoint chosen on validation" if name == "cnn" else "linear baseline (L2 chosen on validation)"
        lines.append(f"{what}, {side}: {_fig(r)}")
    lines.append(_chance(m["chance"], side))
    return lines
