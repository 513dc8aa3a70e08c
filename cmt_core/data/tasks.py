"""Grasping tasks per object category, with hand-written paraphrased task texts.

A :class:`Task` says which semantic parts of the object the hand may touch (the part names
of :mod:`cmt_core.data.categories`) and, optionally, the side the hand comes from
(``approach``, in the category's canonical frame: ``"+z"`` = from above). Each task has at
least five paraphrases; the paper's CapGrasp annotations average five texts per grasp
(appendix A.4), and training picks one at random.

    from cmt_core.data.tasks import tasks_for, find_task
    find_task("hold the mug by its handle").parts     # ('handle',)
    [t.name for t in tasks_for("mug")]                # ['hold_handle', 'wrap_body', 'pinch_rim']

The table is plain data (:data:`TASKS`); :func:`validate_tasks` checks it against the
category table (every part exists, 2–4 tasks per category, ≥ 5 distinct texts each, no text
shared between tasks).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from ..errors import CmtError

Approach = Literal["+x", "-x", "+y", "-y", "+z", "-z"]
APPROACHES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
MIN_TEXTS = 5  #: paraphrases per task, at least
TASKS_PER_CATEGORY = (2, 4)  #: inclusive range of tasks per category


class UnknownTaskError(CmtError, KeyError):
    """A task text or name that matches no task (or, without a category, several)."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self.args[0]


class TaskDefinitionError(CmtError):
    """The task table is inconsistent with the categories (missing part, too few texts...)."""


@dataclass(frozen=True)
class Task:
    """One way to grasp objects of a category, described by the parts it may touch."""

    category: str  #: category key, e.g. ``"mug"``
    name: str  #: snake_case, unique within the category, e.g. ``"hold_handle"``
    parts: tuple[str, ...]  #: semantic parts the hand may touch (the task's contact region)
    approach: Approach | None  #: side the hand comes from in the object frame, or None (any)
    texts: tuple[str, ...]  #: paraphrased instructions; ``texts[0]`` is the canonical one

    @property
    def key(self) -> str:
        """Globally unique ``"category/name"``."""
        return f"{self.category}/{self.name}"

    @property
    def text(self) -> str:
        return self.texts[0]

    def applies_to(self, present_parts: Iterable[str]) -> bool:
        """True when an instance with ``present_parts`` has every part this task touches
        (a pen without a click button cannot be clicked)."""
        return set(self.parts) <= set(present_parts)


def _t(category: str, name: str, parts: Sequence[str], approach: Approach | None,
       *texts: str) -> Task:
    return Task(category, name, tuple(parts), approach, tuple(texts))


#: The task table: 2-4 tasks per category, each with at least five paraphrases.
TASKS: tuple[Task, ...] = (
    # ------------------------------------------------------------------ binoculars
    _t("binoculars", "look_through", ("body",), None,
       "hold the binoculars by the barrels to look through them",
       "grip the binocular barrels as if bringing them up to your eyes",
       "wrap your fingers around the barrels of the binoculars to use them",
       "take hold of the binoculars' barrels to watch something far away",
       "grasp the binoculars around the tubes, ready to look through",
       "hold the binoculars the way you would for birdwatching"),
    _t("binoculars", "adjust_focus", ("body", "wheel"), None,
       "hold the binoculars and turn the focus wheel",
       "grip the binoculars with a finger on the focusing wheel",
       "adjust the focus of the binoculars with your index finger on the wheel",
       "hold the barrels and rest a fingertip on the central focus knob",
       "grasp the binoculars so you can roll the focus wheel",
       "focus the binoculars by turning the wheel between the barrels"),
    _t("binoculars", "lift_by_bridge", ("bridge",), "+z",
       "pick up the binoculars by the hinge between the barrels",
       "lift the binoculars from above by their central bridge",
       "grab the binoculars by the bridge joining the two tubes",
       "take the binoculars off the table holding the middle hinge",
       "pinch the binoculars' bridge to carry them",
       "hold the binoculars by the center hinge"),
    # ------------------------------------------------------------------ bottle
    _t("bottle", "pour", ("body",), None,
       "grasp the bottle body to pour",
       "hold the bottle around its body and pour from it",
       "wrap your hand around the middle of the bottle to pour a drink",
       "grip the bottle's body firmly so you can tip it and pour",
       "take the bottle by its belly to pour the liquid out",
       "pour from the bottle holding it by the wide part"),
    _t("bottle", "hold_neck", ("neck",), None,
       "hold the bottle by its neck",
       "grab the bottle around the narrow neck",
       "pick up the bottle by the neck",
       "carry the bottle gripping it just below the cap",
       "take hold of the bottle's neck",
       "grip the slim upper part of the bottle"),
    _t("bottle", "open_cap", ("cap",), "+z",
       "unscrew the bottle cap",
       "twist the cap off the bottle",
       "grip the bottle cap to open it",
       "open the bottle by turning its cap",
       "pinch the screw cap of the bottle and twist",
       "take the lid off the bottle"),
    # ------------------------------------------------------------------ camera
    _t("camera", "take_photo", ("grip", "button", "body"), None,
       "hold the camera by its grip and press the shutter",
       "take a picture holding the camera's hand grip",
       "grip the camera with your finger on the shutter button",
       "hold the camera ready to shoot a photo",
       "wrap your fingers around the camera grip and snap a photo",
       "hold the camera the way a photographer does, finger on the release"),
    _t("camera", "support_lens", ("lens",), None,
       "cradle the camera's lens barrel",
       "hold the camera by the lens",
       "support the camera from underneath the lens",
       "grip the lens of the camera to zoom or focus",
       "take hold of the camera's lens barrel",
       "turn the lens ring of the camera"),
    _t("camera", "lift_from_top", ("body", "viewfinder"), "+z",
       "pick the camera up from above by its body",
       "lift the camera off the table by grabbing the top of the body",
       "grab the camera body from above",
       "take the camera by the top housing to move it",
       "pick up the camera holding it across the top",
       "carry the camera by its body, hand over the top"),
    # ------------------------------------------------------------------ cylinder bottle
    _t("cylinder_bottle", "drink", ("body",), None,
       "hold the cylindrical bottle around its middle to drink",
       "grab the cylinder bottle by its body to take a sip",
       "wrap your hand around the straight bottle",
       "grip the tube-shaped bottle in the middle",
       "hold the thermos around its body",
       "take the cylinder bottle in your hand to drink from it"),
    _t("cylinder_bottle", "open_cap", ("cap",), "+z",
       "unscrew the cap of the cylindrical bottle",
       "twist open the lid of the cylinder bottle",
       "grip the cylinder bottle's cap to open it",
       "turn the cap on top of the thermos",
       "take the lid off the cylindrical bottle from above",
       "open the straight bottle by twisting its cap"),
    _t("cylinder_bottle", "hand_over", ("base", "body"), None,
       "hand the cylinder bottle over holding its lower part",
       "pass the cylindrical bottle to someone by gripping near the bottom",
       "hold the cylinder bottle low on its body to give it away",
       "offer the thermos to a person, holding it near the base",
       "grab the lower end of the cylinder bottle to hand it over",
       "give the straight bottle to someone while holding its bottom half"),
    # ------------------------------------------------------------------ eyeglasses
    _t("eyeglasses", "put_on", ("temple",), None,
       "hold the glasses by the temples to put them on",
       "grab both arms of the eyeglasses to put them on your face",
       "put on the spectacles holding their side arms",
       "hold the eyeglasses by the earpieces",
       "take the glasses by their arms as if to wear them",
       "grip the temple arms of the glasses"),
    _t("eyeglasses", "lift_by_bridge", ("bridge",), "+z",
       "pick up the glasses by the bridge",
       "lift the eyeglasses by the part over the nose",
       "pinch the bridge of the spectacles to pick them up",
       "take the glasses from above by their nose bridge",
       "grab the eyeglasses at the middle of the frame",
       "hold the glasses by the bridge between the lenses"),
    _t("eyeglasses", "hold_frame", ("rim",), None,
       "hold the frame by its rim to clean the lenses",
       "grip the eyeglasses by the rim around a lens",
       "hold the glasses by the frame edge",
       "pinch the rim of the spectacles",
       "take the eyeglasses by the frame around the lenses",
       "hold the glasses steady by the lens rim while wiping them"),
    # ------------------------------------------------------------------ frying pan
    _t("frying_pan", "cook", ("handle",), None,
       "hold the frying pan by its handle to cook",
       "grab the pan's handle to fry something",
       "grip the skillet by the handle",
       "take the frying pan by the long handle and toss the food",
       "hold the handle of the pan while cooking",
       "lift the frying pan by its handle"),
    _t("frying_pan", "carry_by_rim", ("rim", "body"), None,
       "grab the frying pan by its edge",
       "hold the pan by the rim of the cooking surface",
       "pick up the skillet by the side of the pan",
       "grip the edge of the frying pan to move it",
       "lift the frying pan holding the rim, not the handle",
       "take the pan by its side wall"),
    _t("frying_pan", "lift_two_points", ("handle", "rim"), None,
       "lift the pan by its handle and rim",
       "hold the frying pan by the handle while steadying the rim",
       "carry the heavy skillet holding both the handle and the edge",
       "grip the pan at the handle and the rim to pour it out",
       "support the frying pan by the handle and the side of the pan",
       "move the frying pan using its handle and its rim"),
    # ------------------------------------------------------------------ hammer
    _t("hammer", "hammer_nail", ("grip",), None,
       "hold the hammer by the end of the handle to drive a nail",
       "grip the hammer at the bottom of the handle and swing",
       "hammer a nail holding the grip",
       "take the hammer by its rubber grip to strike",
       "hold the hammer's grip firmly to pound a nail",
       "swing the hammer holding it near the end"),
    _t("hammer", "choke_up", ("handle",), None,
       "hold the hammer near the head for gentle taps",
       "choke up on the hammer handle for a precise blow",
       "grip the hammer shaft just below the head",
       "hold the upper part of the hammer's handle",
       "take the hammer by the middle of its shaft to tap lightly",
       "grab the hammer handle close to the head"),
    _t("hammer", "hand_over", ("head",), None,
       "pass the hammer by holding its head",
       "hand the hammer to someone, gripping the head",
       "hold the hammer by the metal head so the handle points away",
       "give the hammer to a person holding it by the head",
       "grab the hammer's head to offer it",
       "take the hammer by its head"),
    # ------------------------------------------------------------------ light bulb
    _t("light_bulb", "screw_in", ("bulb",), None,
       "hold the light bulb by the glass to screw it in",
       "grip the bulb's glass and twist it into the socket",
       "screw in the light bulb holding the glass part",
       "turn the light bulb by its glass to fit it",
       "take the bulb by the glass and screw it into the lamp",
       "twist the light bulb holding the round glass"),
    _t("light_bulb", "hold_base", ("base", "neck"), None,
       "pick up the bulb by its metal base",
       "hold the light bulb by the screw cap",
       "grip the light bulb at the threaded base",
       "take the bulb by the metal end without touching the glass",
       "hold the lamp bulb by its base",
       "pinch the screw base of the light bulb"),
    _t("light_bulb", "pinch_neck", ("neck", "bulb"), None,
       "pinch the light bulb at its neck",
       "hold the bulb where the glass meets the base",
       "grip the narrow neck of the light bulb",
       "take the light bulb by the neck just above the thread",
       "hold the bulb lightly around its neck",
       "grab the light bulb by the narrow part of the glass"),
    # ------------------------------------------------------------------ lotion pump
    _t("lotion_pump", "press_pump", ("pump",), "+z",
       "press down on the pump to dispense lotion",
       "push the lotion pump head with your palm",
       "pump some lotion by pressing the top",
       "press the pump of the lotion bottle",
       "dispense soap by pushing the pump down",
       "push down the pump head of the dispenser"),
    _t("lotion_pump", "hold_body", ("body",), None,
       "hold the lotion bottle by its body",
       "grab the pump bottle around the middle",
       "wrap your hand around the lotion bottle",
       "pick up the lotion dispenser by its bottle",
       "hold the soap dispenser around its body",
       "grip the body of the pump bottle"),
    _t("lotion_pump", "unscrew_collar", ("neck",), None,
       "twist the pump collar to open the bottle",
       "unscrew the pump from the lotion bottle",
       "grip the collar under the pump and turn it",
       "turn the screw ring of the lotion pump",
       "hold the lotion bottle's neck ring to unscrew the pump",
       "loosen the pump by twisting the collar"),
    # ------------------------------------------------------------------ mouse
    _t("mouse", "use", ("body", "button"), "+z",
       "rest your hand on the mouse to use it",
       "hold the computer mouse with your palm on top",
       "grip the mouse with your fingers on the buttons",
       "use the mouse with a palm grip",
       "put your hand over the mouse to move the cursor",
       "hold the mouse ready to click"),
    _t("mouse", "scroll", ("wheel", "button", "body"), "+z",
       "scroll with the mouse wheel",
       "hold the mouse and roll the scroll wheel",
       "place a finger on the mouse wheel to scroll the page",
       "turn the mouse's scroll wheel with your index finger",
       "use the scroll wheel on the mouse",
       "grip the mouse and scroll down"),
    _t("mouse", "pick_up", ("body",), None,
       "pick the mouse up by its sides",
       "lift the mouse holding its sides",
       "pinch the computer mouse on both sides to lift it",
       "grab the mouse from the sides and move it",
       "take the mouse off the desk",
       "pick up the mouse without pressing the buttons"),
    # ------------------------------------------------------------------ mug
    _t("mug", "hold_handle", ("handle",), None,
       "hold the mug by its handle",
       "grab the mug's handle to drink coffee",
       "pick up the mug using the handle",
       "hook your fingers through the handle of the mug",
       "lift the coffee mug by the handle",
       "drink from the mug holding its handle"),
    _t("mug", "wrap_body", ("body",), None,
       "wrap your hand around the mug body",
       "hold the mug around its side to warm your hand",
       "grip the body of the mug, not the handle",
       "take the mug by its outer wall",
       "clasp the mug around the middle",
       "hold the cup of coffee by its body"),
    _t("mug", "pinch_rim", ("rim",), "+z",
       "pick up the mug by its rim from above",
       "pinch the top edge of the mug",
       "grab the mug by the rim",
       "lift the mug holding its lip",
       "hold the mug by the edge of the opening",
       "take the empty mug by its rim"),
    # ------------------------------------------------------------------ pen
    _t("pen", "write", ("grip", "body"), None,
       "pinch the pen to write",
       "hold the pen as if writing",
       "grip the pen near the tip to write a note",
       "take the pen in a writing grip",
       "hold the ballpoint pen at its grip section",
       "write with the pen"),
    _t("pen", "click", ("button", "body"), None,
       "click the pen's button",
       "press the top of the pen to click it",
       "push the click button at the end of the pen",
       "hold the pen and press its button with the thumb",
       "retract the pen tip by clicking the top",
       "click the ballpoint pen open"),
    _t("pen", "pick_up", ("body",), "+z",
       "pick the pen up from the table",
       "lift the pen by its barrel",
       "grab the pen from above",
       "take the pen by its middle",
       "pinch the pen body to pick it up",
       "pick up the ballpoint from the desk"),
    # ------------------------------------------------------------------ phone
    _t("phone", "call", ("body",), None,
       "hold the phone to your ear to make a call",
       "grip the phone by its sides to talk",
       "hold the smartphone as if answering a call",
       "take the phone in your hand and call someone",
       "hold the mobile phone against your ear",
       "grab the phone to take a call"),
    _t("phone", "type", ("body", "screen"), None,
       "hold the phone and type with your thumb",
       "text on the smartphone holding it in one hand",
       "grip the phone and tap the screen",
       "hold the mobile and scroll with your thumb",
       "use the touchscreen of the phone while holding it",
       "type a message on the phone"),
    _t("phone", "press_button", ("button", "body"), None,
       "press the phone's side button",
       "push the power button on the side of the phone",
       "hold the phone and press the volume key",
       "squeeze the side buttons of the smartphone",
       "turn the phone on with its side button",
       "press a button on the edge of the mobile"),
    # ------------------------------------------------------------------ power drill
    _t("power_drill", "drill", ("handle", "trigger"), None,
       "hold the drill by its handle with a finger on the trigger",
       "grip the power drill to drill a hole",
       "hold the drill like a pistol and pull the trigger",
       "take the cordless drill by the handle and press the trigger",
       "drill into the wall holding the grip",
       "use the power drill holding its handle"),
    _t("power_drill", "carry", ("body",), "+z",
       "carry the drill by the top of its housing",
       "pick up the power drill from above by the motor housing",
       "grab the drill body to move it",
       "lift the drill holding its barrel",
       "hold the power drill by the top part",
       "take the drill by its body, not the handle"),
    _t("power_drill", "change_bit", ("chuck",), None,
       "grip the chuck to change the bit",
       "twist the drill's chuck to loosen the bit",
       "hold the front chuck of the power drill",
       "tighten the chuck of the drill",
       "turn the chuck at the front of the drill",
       "grab the drill's chuck to swap bits"),
    # ------------------------------------------------------------------ screwdriver
    _t("screwdriver", "turn_screw", ("handle",), None,
       "hold the screwdriver handle to turn a screw",
       "grip the screwdriver by the handle and tighten a screw",
       "use the screwdriver holding its handle",
       "twist the screwdriver by its handle",
       "grab the screwdriver handle and loosen the screw",
       "hold the screwdriver to drive a screw"),
    _t("screwdriver", "guide_shaft", ("shaft", "handle"), None,
       "hold the shaft to guide the screwdriver",
       "steady the screwdriver by its shaft while turning the handle",
       "pinch the metal shaft of the screwdriver for precision",
       "hold the screwdriver near the tip to keep it straight",
       "guide the screwdriver with fingers on the shaft",
       "grip both the handle and the shaft of the screwdriver"),
    _t("screwdriver", "hand_over", ("shaft",), None,
       "hand over the screwdriver by its shaft",
       "pass the screwdriver holding the metal shaft",
       "give the screwdriver to someone handle first",
       "hold the screwdriver by the shaft so the handle points out",
       "offer the screwdriver holding its shaft",
       "hand the screwdriver over safely by its shank"),
    # ------------------------------------------------------------------ teapot
    _t("teapot", "pour", ("handle",), None,
       "hold the teapot by its handle to pour tea",
       "pour tea gripping the teapot handle",
       "lift the teapot by the handle",
       "grab the handle of the teapot and pour",
       "pick up the teapot using its handle",
       "take the teapot by the handle to serve tea"),
    _t("teapot", "lift_lid", ("knob", "lid"), "+z",
       "lift the teapot lid by its knob",
       "take the lid off the teapot",
       "pinch the knob on the teapot lid",
       "open the teapot by lifting the lid",
       "grab the little knob on top of the teapot",
       "remove the teapot's lid"),
    _t("teapot", "cup_body", ("body",), None,
       "hold the teapot around its body",
       "cup the round body of the teapot",
       "grab the teapot by its belly",
       "wrap your hand around the teapot",
       "carry the teapot holding its body",
       "pick up the teapot by the pot itself"),
    # ------------------------------------------------------------------ bowl
    _t("bowl", "hold_side", ("body", "rim"), None,
       "hold the bowl from the side",
       "grip the bowl by its side wall",
       "grab the bowl with your fingers on the outside",
       "take the bowl by its side",
       "hold the soup bowl on its side",
       "pick up the bowl gripping its outer wall"),
    _t("bowl", "pinch_rim", ("rim",), "+z",
       "pick up the bowl by its rim",
       "pinch the edge of the bowl",
       "grab the bowl by the rim from above",
       "lift the bowl holding its lip",
       "hold the bowl by the edge",
       "take the bowl by the rim"),
    _t("bowl", "support_base", ("base", "body"), "-z",
       "support the bowl from below",
       "hold the bowl underneath by its foot",
       "carry the bowl on your palm",
       "cradle the bowl from the bottom",
       "lift the bowl with your hand under it",
       "hold the bowl from beneath"),
    # ------------------------------------------------------------------ cup
    _t("cup", "drink", ("body",), None,
       "hold the cup to drink",
       "grab the cup around its side",
       "wrap your fingers around the cup",
       "take the glass cup in your hand to drink",
       "hold the tumbler by its body",
       "drink from the cup"),
    _t("cup", "pinch_rim", ("rim",), "+z",
       "pick up the cup by its rim",
       "pinch the edge of the cup from above",
       "grab the cup by the top edge",
       "lift the empty cup by its lip",
       "hold the cup by the rim",
       "take the cup from above by its rim"),
    _t("cup", "hold_handle", ("handle",), None,
       "hold the teacup by its handle",
       "grab the cup's little handle",
       "pinch the handle of the teacup to sip",
       "lift the cup by its handle",
       "drink from the teacup holding the handle",
       "take the cup by the handle"),
    # ------------------------------------------------------------------ flashlight
    _t("flashlight", "switch_on", ("body", "button"), None,
       "hold the flashlight and press its switch",
       "turn on the flashlight with your thumb on the button",
       "grip the torch and click it on",
       "hold the flashlight body and push the power button",
       "switch on the flashlight",
       "press the button of the flashlight"),
    _t("flashlight", "hold_head", ("head",), None,
       "hold the flashlight by its head",
       "grab the torch by the front",
       "grip the flashlight near the lens",
       "take the flashlight by the wide head",
       "hold the front of the flashlight",
       "hold the torch by the head and point it"),
    _t("flashlight", "unscrew_tail", ("tail", "body"), None,
       "unscrew the tail cap to change batteries",
       "twist off the back of the flashlight",
       "grip the flashlight's end cap and turn it",
       "open the battery compartment of the torch",
       "turn the tail cap of the flashlight",
       "hold the flashlight and unscrew its tail"),
    # ------------------------------------------------------------------ game controller
    _t("game_controller", "play", ("grip", "joystick", "button"), None,
       "hold the controller by its grip with the thumb on the stick",
       "grip the gamepad to play a game",
       "hold the game controller with your thumb on the joystick",
       "take the controller in hand ready to play",
       "hold the gamepad grip and press the buttons",
       "play with the game controller"),
    _t("game_controller", "pull_trigger", ("trigger", "grip"), None,
       "pull the controller's trigger",
       "hold the grip and squeeze the shoulder trigger",
       "press the trigger on the back of the gamepad",
       "grip the controller with your finger on the trigger",
       "squeeze the bumper of the game controller",
       "hold the controller and press the trigger"),
    _t("game_controller", "pick_up", ("body",), "+z",
       "pick up the controller from the table",
       "grab the gamepad by its middle",
       "lift the game controller from above",
       "take the controller by its body",
       "pick the gamepad up without pressing anything",
       "hold the controller by the center"),
    # ------------------------------------------------------------------ headphones
    _t("headphones", "put_on", ("earcup",), None,
       "hold the headphones by the ear cups to put them on",
       "grab both ear cups of the headphones",
       "put on the headphones holding the earpieces",
       "take the headphones by the cups",
       "grip the headphone ear cup",
       "hold the headphones by their speakers"),
    _t("headphones", "carry_band", ("headband",), "+z",
       "carry the headphones by the headband",
       "pick up the headphones by the band",
       "lift the headphones by the arc on top",
       "hold the headphones by the headband",
       "grab the headphones' band to hang them up",
       "take the headset by its headband"),
    _t("headphones", "adjust_slider", ("slider", "headband"), None,
       "adjust the headband slider",
       "pull the slider to resize the headphones",
       "extend the headphones by their sliding arms",
       "hold the slider of the headphones to adjust the size",
       "change the length of the headband with the slider",
       "grip the sliding part above the ear cup"),
    # ------------------------------------------------------------------ knife
    _t("knife", "cut", ("handle",), None,
       "hold the knife by its handle to cut",
       "grip the knife handle and slice the bread",
       "cut with the knife holding the handle",
       "take the kitchen knife by the handle",
       "hold the knife to chop vegetables",
       "grab the handle of the knife"),
    _t("knife", "hand_over", ("blade",), None,
       "hand the knife over by holding the blade flat",
       "pass the knife handle first, holding the spine of the blade",
       "give the knife to someone by holding its blade",
       "hold the knife by the flat of the blade to hand it over",
       "offer the knife handle-first",
       "pinch the blade of the knife to pass it safely"),
    _t("knife", "pinch_grip", ("handle", "blade"), None,
       "use a pinch grip on the blade for chopping",
       "hold the knife with thumb and finger on the blade heel",
       "grip the knife like a chef, pinching the blade",
       "choke up on the knife with a pinch grip",
       "hold the knife where the blade meets the handle",
       "pinch the knife's blade above the handle for control"),
    # ------------------------------------------------------------------ trigger sprayer
    _t("trigger_sprayer", "spray", ("trigger", "neck", "head"), None,
       "hold the spray bottle and pull the trigger",
       "squeeze the trigger of the sprayer",
       "spray by pulling the trigger with your fingers",
       "grip the sprayer neck and press the trigger",
       "spray the cleaner",
       "pull the trigger of the spray bottle"),
    _t("trigger_sprayer", "hold_body", ("body",), None,
       "hold the spray bottle by its body",
       "grab the sprayer around the bottle",
       "pick up the spray bottle by the container",
       "wrap your hand around the spray bottle",
       "hold the cleaning bottle around the middle",
       "carry the trigger sprayer by the bottle"),
    _t("trigger_sprayer", "unscrew_head", ("neck", "head"), None,
       "unscrew the sprayer head",
       "twist the spray nozzle off the bottle",
       "open the spray bottle by turning the cap",
       "grip the collar of the sprayer and unscrew it",
       "take the trigger head off the bottle",
       "turn the sprayer top to refill the bottle"),
    # ------------------------------------------------------------------ wineglass
    _t("wineglass", "hold_stem", ("stem",), None,
       "hold the wine glass by its stem",
       "grip the stem of the wineglass",
       "pick up the glass by the stem",
       "drink wine holding the glass by its stem",
       "pinch the wineglass stem",
       "take the wine glass by the thin stem"),
    _t("wineglass", "cup_bowl", ("bowl",), None,
       "cup the bowl of the glass to warm the wine",
       "hold the wine glass by the bowl",
       "wrap your hand around the wineglass bowl",
       "grab the glass by its bowl",
       "hold the round part of the wine glass",
       "cradle the bowl of the wineglass in your palm"),
    _t("wineglass", "hold_foot", ("base", "stem"), None,
       "hold the glass by the foot",
       "pinch the base of the wine glass",
       "hold the wineglass at its foot like a sommelier",
       "grip the wine glass by the flat base",
       "take the wineglass by the foot and swirl it",
       "lift the wine glass by its base"),
)


# ----------------------------------------------------------------------------- lookups


def normalize_text(text: str) -> str:
    """Case-, whitespace- and end-punctuation-insensitive form of a task text or name."""
    t = re.sub(r"\s+", " ", str(text).strip().lower())
    return t.rstrip(" .!?")


def all_tasks() -> tuple[Task, ...]:
    return TASKS


def tasks_for(category: str) -> list[Task]:
    """The tasks of ``category`` (raises UnknownCategoryError for an unknown category)."""
    from .categories.registry import get_category

    key = get_category(category).name
    return [t for t in TASKS if t.category == key]


def find_task(text_or_name: str, category: str | None = None) -> Task:
    """The task whose paraphrase, name (``"hold_handle"``) or key (``"mug/hold_handle"``)
    is ``text_or_name``, matched case- and whitespace-insensitively.

    With ``category``, only its tasks are searched. Raises :class:`UnknownTaskError` naming
    the candidate tasks when nothing (or, for a bare name without a category, more than one
    task) matches.
    """
    if category is not None:
        pool = tasks_for(category)
    else:
        pool = list(TASKS)
    q = normalize_text(text_or_name)
    q_name = q.replace(" ", "_").replace("-", "_")
    hits = [t for t in pool if q in (normalize_text(x) for x in t.texts)]
    if not hits:
        hits = [t for t in pool if q_name in (t.name, t.key)]
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise UnknownTaskError(
            f"task {text_or_name!r} matches several tasks: {', '.join(t.key for t in hits)}; "
            "pass category= or use the full 'category/name' key")
    if category is not None:
        listed = "; ".join(f"{t.name} ({t.text!r})" for t in pool)
        raise UnknownTaskError(
            f"no task of {pool[0].category if pool else category!r} matches {text_or_name!r}; "
            f"its tasks are: {listed}")
    raise UnknownTaskError(
        f"no task matches {text_or_name!r}; pass category= to see that category's tasks, or "
        f"use one of the {len(TASKS)} known texts (cmt_core.data.tasks.TASKS)")


def task_texts(category: str | None = None) -> list[tuple[str, Task]]:
    """Every (text, task) pair, for one category or all."""
    pool = tasks_for(category) if category is not None else TASKS
    return [(text, t) for t in pool for text in t.texts]


def validate_tasks(tasks: Sequence[Task] = TASKS,
                   categories: Mapping[str, object] | None = None) -> None:
    """Check ``tasks`` against ``categories`` (default: the category table).

    Raises :class:`TaskDefinitionError` listing every problem: a category without 2–4
    tasks, an unknown category, a task touching a part its category lacks, a bad approach,
    fewer than :data:`MIN_TEXTS` distinct texts, or a text shared by two tasks.
    """
    if categories is None:
        from .categories.registry import CATEGORIES

        categories = CATEGORIES
    problems: list[str] = []
    seen_text: dict[str, str] = {}
    names: set[str] = set()
    for t in tasks:
        spec = categories.get(t.category)
        if spec is None:
            problems.append(f"{t.key}: unknown category {t.category!r}")
            continue
        parts = tuple(getattr(spec, "parts"))
        missing = [p for p in t.parts if p not in parts]
        if not t.parts:
            problems.append(f"{t.key}: touches no parts")
        if missing:
            problems.append(f"{t.key}: parts {missing} are not parts of {t.category} {parts}")
        if t.approach is not None and t.approach not in APPROACHES:
            problems.append(f"{t.key}: approach {t.approach!r} is not one of {APPROACHES} or None")
        if t.key in names:
            problems.append(f"{t.key}: duplicate task name")
        names.add(t.key)
        distinct = {normalize_text(x) for x in t.texts}
        if len(distinct) < MIN_TEXTS:
            problems.append(f"{t.key}: {len(distinct)} distinct texts, need at least {MIN_TEXTS}")
        for x in distinct:
            if x in seen_text and seen_text[x] != t.key:
                problems.append(f"{t.key}: text {x!r} is also a text of {seen_text[x]}")
            seen_text[x] = t.key
    lo, hi = TASKS_PER_CATEGORY
    for cat in categories:
        n = sum(1 for t in tasks if t.category == cat)
        if not lo <= n <= hi:
            problems.append(f"{cat}: {n} tasks, expected {lo}-{hi}")
    if problems:
        raise TaskDefinitionError("task table problems:\n  " + "\n  ".join(problems))
