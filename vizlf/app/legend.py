"""A Qt key for the viewer's false-colour and scalar images: a colour ramp
with its end values, or swatches for special values (empty samples, holes,
pixels outside the object).  It draws a :class:`vizlf.viz.channels.Legend`."""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets


class LegendBar(QtWidgets.QWidget):
    """One line under a view: ``title  low [ramp] high   [■] swatch ...``;
    hidden while the view shows the scene's own colours (no legend)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.legend = None
        self.setFixedHeight(22)
        self.setVisible(False)

    def set_legend(self, legend) -> None:
        self.legend = legend
        self.setVisible(legend is not None)
        if legend is not None:
            self.setToolTip(self.text())
        self.update()

    def text(self) -> str:
        """The legend in words (its tooltip, and what tests read)."""
        lg = self.legend
        if lg is None:
            return ""
        parts = [lg.title]
        if lg.ramp is not None:
            parts.append(f"{lg.low} … {lg.high}")
        parts += [f"{label}" for label, _ in lg.swatches]
        return "; ".join(parts)

    def paintEvent(self, _event) -> None:
        lg = self.legend
        if lg is None:
            return
        painter = QtGui.QPainter(self)
        metrics = painter.fontMetrics()
        h = self.height()
        box = h - 8
        x = 4

        def label(text):
            nonlocal x
            painter.setPen(self.palette().color(QtGui.QPalette.WindowText))
            painter.drawText(QtCore.QRectF(x, 0, metrics.horizontalAdvance(text) + 2, h),
                             QtCore.Qt.AlignVCenter, text)
            x += metrics.horizontalAdvance(text) + 8

        label(lg.title)
        if lg.ramp is not None:
            label(lg.low)
            width = 120
            grad = QtGui.QLinearGradient(x, 0, x + width, 0)
            n = len(lg.ramp)
            for i, c in enumerate(lg.ramp):
                grad.setColorAt(i / max(n - 1, 1), QtGui.QColor(*(int(v) for v in c)))
            painter.fillRect(QtCore.QRectF(x, 4, width, box), grad)
            painter.setPen(QtGui.QColor(90, 90, 90))
            painter.drawRect(QtCore.QRectF(x, 4, width, box))
            x += width + 8
            label(lg.high)
        for text, colour in lg.swatches:
            painter.fillRect(QtCore.QRectF(x, 4, box, box),
                             QtGui.QColor(*(int(v) for v in colour)))
            painter.setPen(QtGui.QColor(90, 90, 90))
            painter.drawRect(QtCore.QRectF(x, 4, box, box))
            x += box + 4
            label(text)
        painter.end()
