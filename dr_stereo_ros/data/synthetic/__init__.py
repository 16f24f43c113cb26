"""
Procedural stereo pairs with exact, occlusion-correct dense ground truth.

A scene is a stack of textured planar layers seen by a rectified camera pair: a
slanted background plane that covers the whole view plus several foreground objects
(polygons, ellipses, blobs, poles, wires, some with holes). Every layer carries an
affine disparity field ``d(x, y) = a + b*x + c*y`` in left-image coordinates and a
texture attached to its surface. A surface point seen at left pixel ``x`` appears at
``x_r = x - d(x, y)`` in the right image, so a right pixel maps back to
``x = (x_r + a + c*y) / (1 - b)``: an affine map. Both views therefore sample each
texture through a single affine warp (``cv2.warpAffine``) and the two views show the
same continuous texture at exactly corresponding points.

Visibility is resolved per pixel with a z-buffer on disparity (larger disparity is
nearer) in *both* views, which equals painter's order far to near and stays correct
for interpenetrating planes. The left ground truth is the front-most layer's ``d``;
a left pixel is occluded when it leaves the right image or when the right view shows
a different, nearer layer at its reprojection.

Textures are photographs shipped inside scikit-image (never its stereo pair) and
procedural patterns (multi-scale noise, stripes, checkerboards, flat and gradient
surfaces). Photometric augmentation differs between the views but never moves pixels,
so the ground truth stays exact and the pair stays rectified.

Modules: ``config`` (:class:`SyntheticConfig`), ``scene`` (planes and shapes),
``texture``, ``render`` (both views, ground truth and occlusion, :func:`render_pair`),
``photometric`` (the augmentation), ``domains`` (named families of settings,
:class:`SyntheticDomain`) and ``dataset`` (:class:`SyntheticStereo`, :class:`DomainMixture`). The
output is a deterministic function of the seed: the committed sample bags, their
references and the validation numbers depend on it bit for bit.
"""

from .config import SyntheticConfig
from .dataset import DomainMixture, SyntheticStereo
from .domains import domain_config, SyntheticDomain
from .render import render_pair, SyntheticSample
from .texture import PHOTO_TEXTURES

__all__ = ['domain_config', 'DomainMixture', 'PHOTO_TEXTURES', 'render_pair', 'SyntheticConfig',
           'SyntheticDomain', 'SyntheticSample', 'SyntheticStereo']
