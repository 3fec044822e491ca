"""The editor's look: a dark palette and style sheet, and colours for port types and states.

One place owns every colour so the canvas, the panels and the viewers agree (a port's
colour on a node is the colour of its wires and of its type in tooltips). Known wire
types get hand-picked colours; any other type, from node packs written later, gets a
stable colour hashed from its name, so a new type never needs an edit here.
"""

from __future__ import annotations

import hashlib

from PySide6.QtGui import QColor, QPalette

BG = QColor(38, 40, 43)
GRID_MINOR = QColor(46, 48, 52)
GRID_MAJOR = QColor(56, 59, 64)
NODE_BODY = QColor(52, 55, 60)
NODE_BORDER = QColor(24, 25, 27)
NODE_SELECTED = QColor(255, 165, 40)
TEXT = QColor(222, 224, 228)
TEXT_DIM = QColor(150, 154, 160)
ERROR = QColor(235, 80, 70)

PORT_COLOURS = {
    "HeadMesh": QColor(230, 190, 120),
    "HairModel": QColor(120, 200, 120),
    "ImpulseDesigns": QColor(240, 120, 200),
    "MotionDB": QColor(90, 170, 250),
    "Animation": QColor(250, 110, 90),
    "CameraTrack": QColor(180, 140, 250),
    "Camera": QColor(200, 170, 255),
    "float": QColor(170, 170, 170),
    "int": QColor(150, 150, 190),
    "str": QColor(200, 200, 150),
    "Any": QColor(200, 200, 200),
}

CATEGORY_COLOURS = {
    "Mesh": QColor(150, 110, 60),
    "Hair": QColor(60, 125, 70),
    "Impulse": QColor(140, 60, 120),
    "Simulation": QColor(45, 100, 160),
    "Camera": QColor(105, 80, 160),
    "Sketch": QColor(160, 130, 50),
    "Match": QColor(50, 130, 140),
    "Deform": QColor(150, 90, 50),
    "Timeline": QColor(160, 70, 70),
    "Render": QColor(170, 70, 110),
    "Export": QColor(90, 100, 110),
    "Presets": QColor(110, 110, 60),
}

# Node evaluation states -> badge colour.
STATE_COLOURS = {
    "ok": QColor(90, 200, 110),
    "cached": QColor(90, 200, 110),
    "dirty": QColor(230, 180, 60),
    "computing": QColor(80, 160, 250),
    "failed": ERROR,
    "incomplete": QColor(130, 130, 130),
    "blocked": QColor(160, 100, 95),
}

GROUP_COLOURS = [
    QColor(240, 150, 70),
    QColor(90, 170, 250),
    QColor(120, 210, 120),
    QColor(230, 110, 170),
    QColor(200, 200, 90),
    QColor(160, 130, 250),
]


def _hashed(name: str, sat: int, val: int) -> QColor:
    h = int(hashlib.sha1(name.encode()).hexdigest()[:6], 16) % 360
    return QColor.fromHsv(h, sat, val)


def port_colour(type_name: str) -> QColor:
    return PORT_COLOURS.get(type_name) or _hashed(type_name, 140, 230)


def category_colour(category: str) -> QColor:
    return CATEGORY_COLOURS.get(category) or _hashed(category, 120, 150)


def group_colour(group: str, index: int = 0) -> QColor:
    known = {"bangs": 0, "side": 1, "back": 2}
    i = known.get(group)
    if i is None:
        i = int(hashlib.sha1(group.encode()).hexdigest()[:4], 16) if group else index
    return GROUP_COLOURS[i % len(GROUP_COLOURS)]


STYLE_SHEET = """
QWidget { color: #dee0e4; background: #2a2c30; font-size: 9pt; }
QMainWindow::separator { background: #1c1d20; width: 3px; height: 3px; }
QDockWidget { titlebar-close-icon: none; }
QDockWidget::title { background: #1f2023; padding: 4px 8px; text-align: left; }
QMenuBar { background: #1f2023; }
QMenuBar::item:selected, QMenu::item:selected { background: #3d5a80; }
QMenu { background: #26282b; border: 1px solid #111; }
QMenu::separator { height: 1px; background: #3a3c40; margin: 3px 6px; }
QToolBar { background: #1f2023; border: none; spacing: 4px; padding: 2px; }
QToolButton { padding: 3px 8px; border-radius: 3px; }
QToolButton:hover { background: #3a3d42; }
QToolButton:checked { background: #3d5a80; }
QStatusBar { background: #1f2023; color: #a0a4aa; }
QLineEdit, QSpinBox, QDoubleSpinBox, QComboBox, QPlainTextEdit {
    background: #1b1c1f; border: 1px solid #3a3c40; border-radius: 3px; padding: 2px 4px;
    selection-background-color: #3d5a80; }
QLineEdit:focus, QSpinBox:focus, QDoubleSpinBox:focus, QPlainTextEdit:focus { border: 1px solid #5a86c0; }
QLineEdit[invalid="true"], QPlainTextEdit[invalid="true"] { border: 1px solid #eb5046; }
QPushButton { background: #3a3d42; border: 1px solid #1c1d20; border-radius: 3px; padding: 3px 10px; }
QPushButton:hover { background: #46494f; }
QPushButton:pressed { background: #3d5a80; }
QSlider::groove:horizontal { height: 4px; background: #1b1c1f; border-radius: 2px; }
QSlider::sub-page:horizontal { background: #4a6fa0; border-radius: 2px; }
QSlider::handle:horizontal { background: #c8ccd2; width: 10px; margin: -5px 0; border-radius: 5px; }
QListWidget, QTreeWidget { background: #1f2023; border: 1px solid #3a3c40; }
QListWidget::item:selected, QTreeWidget::item:selected { background: #3d5a80; }
QTabBar::tab { background: #232528; padding: 4px 10px; border: 1px solid #1c1d20; }
QTabBar::tab:selected { background: #34373c; }
QScrollBar:vertical { background: #222427; width: 10px; }
QScrollBar::handle:vertical { background: #44474d; border-radius: 4px; min-height: 20px; }
QScrollBar::add-line, QScrollBar::sub-line { height: 0; width: 0; }
QLabel#paramHeader { font-size: 11pt; font-weight: bold; }
QLabel#dim { color: #969aa0; }
QLabel#error { color: #eb5046; }
QGroupBox { border: 1px solid #3a3c40; border-radius: 4px; margin-top: 10px; padding-top: 6px; }
QGroupBox::title { subcontrol-origin: margin; left: 8px; padding: 0 4px; color: #a0a4aa; }
QToolTip { background: #111214; color: #e6e6e6; border: 1px solid #555; padding: 4px; }
"""


def apply(app) -> None:
    """Fusion style, a dark palette (for widgets the sheet does not reach) and the sheet."""
    app.setStyle("Fusion")
    pal = QPalette()
    pal.setColor(QPalette.Window, QColor(42, 44, 48))
    pal.setColor(QPalette.WindowText, TEXT)
    pal.setColor(QPalette.Base, QColor(27, 28, 31))
    pal.setColor(QPalette.AlternateBase, QColor(36, 38, 41))
    pal.setColor(QPalette.Text, TEXT)
    pal.setColor(QPalette.Button, QColor(58, 61, 66))
    pal.setColor(QPalette.ButtonText, TEXT)
    pal.setColor(QPalette.Highlight, QColor(61, 90, 128))
    pal.setColor(QPalette.HighlightedText, QColor(255, 255, 255))
    pal.setColor(QPalette.ToolTipBase, QColor(17, 18, 20))
    pal.setColor(QPalette.ToolTipText, TEXT)
    app.setPalette(pal)
    app.setStyleSheet(STYLE_SHEET)
